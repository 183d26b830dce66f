"""Structured-config schemas of the drumming runs, registered by :func:`register_drum_configs`.

* ``schema/env/drumkit`` (:class:`DrumEnvConfig`): the kit, control rate, count-in and skills of
  ``conf/env/drumkit.yaml`` (the options of :class:`blend_rl.envs.drumkit.env.DrumKitConfig` a run needs).
* ``schema/algo/trajopt`` (:class:`TrajOptConfig`): trajectory optimisation, ``conf/algo/trajopt.yaml``.
* ``evaluate_schema`` (:class:`EvaluateConfig`): the root of ``conf/evaluate.yaml`` (``python evaluate.py``).
* ``base_config`` again, extended by the top-level key ``score`` (the score a drum run plays: a MIDI / JSON
  file path or an inline list; ``python train.py experiment=drum_trajopt score=<file.mid>``). The extension
  is built on whatever ``base_config`` is registered when this runs, so call it last.

Like :mod:`blend_rl.config`, the comments documenting each key live beside the key in the YAML files, and the
module imports nothing heavy (``train.py --help`` stays fast).
"""

from __future__ import annotations

from dataclasses import dataclass, field, make_dataclass
from typing import Any

__all__ = [
    "NEURAL_ENV_KEYS",
    "SKILLS_HINT",
    "DrumEnvConfig",
    "EvaluateConfig",
    "TrajOptConfig",
    "drumkit_options",
    "register_drum_configs",
]

#: The command that makes ``env.skills`` (stroke ProMPs), named by the messages about a missing or unreadable one.
SKILLS_HINT = "python -m blend_rl.drum.fit_skills --demos data/drum/demos.npz --out data/drum/skills.pt"


@dataclass
class DrumEnvConfig:
    name: str = "drumkit"
    kind: str = "drumkit"
    dof: int = 7
    pads: list[dict[str, Any]] | None = None
    control_hz: float = 100.0
    max_delta: float = 0.5
    count_in_s: float = 1.0
    tail_s: float = 0.5
    skills: str | None = "data/drum/skills.pt"
    note_map: dict[str, list[int]] | None = None
    drop_unknown: bool = False
    min_gap_s: float = 0.25
    refractory_s: float = 0.03
    speed_range: list[float] = field(default_factory=lambda: [0.3, 3.0])
    vaj_alpha: float = 1.0e9
    hit_tolerance_s: float = 0.1
    render_width: int = 320
    render_height: int = 240
    shadow_size: int = 512
    camera: str = "side"
    # the learned-policy keys (experiment=drum_sac / drum_blend); DrumKitConfig's defaults otherwise
    action_mode: str = "delta"
    action_range: float | None = None
    n_upcoming: int = 4
    horizon_s: float = 2.0
    recent_note: bool = False
    obs_scaling: bool = False
    reward_weights: dict[str, float] = field(
        default_factory=lambda: {"promp": 1.0, "vaj": 1.0, "hit": 10.0, "wrong": 10.0}
    )
    promp_floor: float | None = None
    hit_sigma_s: float = 0.02
    velocity_sigma: float | None = None
    wrong_pad_penalty: float = 1.0
    extra_hit_penalty: float = 1.0
    miss_penalty: float = 1.0
    init_noise: float = 0.01
    random_duration_s: float = 8.0
    random_bpm_range: list[float] = field(default_factory=lambda: [60.0, 140.0])
    random_velocity_range: list[int] = field(default_factory=lambda: [40, 127])
    random_grid: list[int] = field(default_factory=lambda: [1, 2, 3, 4])
    random_off_grid_prob: float = 0.15
    random_sustain_prob: float = 0.0
    random_pads: list[str] | None = None
    # neural runs: the reward split by pad (DrumKitEnv's info["pad_reward_terms"]) and the one to train on
    subrewards: dict[str, dict[str, float]] = field(default_factory=dict)
    subreward: str | None = None
    eval_video_s: float = 4.0
    eval_window_s: float = 0.05


#: Keys of DrumEnvConfig that configure the neural pipeline (training, evaluation), not DrumKitEnv.
NEURAL_ENV_KEYS = ("subrewards", "subreward", "eval_video_s", "eval_window_s")
_TUPLE_KEYS = ("speed_range", "random_bpm_range", "random_velocity_range", "random_grid")


@dataclass
class TrajOptConfig:
    name: str = "trajopt"
    iterations: int = 500
    optimizer: str = "lbfgs"
    lr: float = 1.0
    history_size: int = 50
    vaj_alpha: float = 1.0e9
    windows: str = "score"
    torque_weight: float = 1.0
    torque_scale: float = 0.8
    clearance_mm: float = 10.0
    clearance_weight: float = 1.0
    strike_depth_mm: float = 3.0
    strike_weight: float = 10.0
    strike_zone_s: float = 0.02
    init: str = "promp"
    feedforward: str = "inverse_dynamics"
    calibrate: bool = True
    calibration_iterations: int = 60
    timing_iterations: int = 5
    timing_tol_ms: float = 1.0
    timing_window_s: float = 0.1
    follow_velocity: bool = True
    velocity_tol: float = 5.0
    velocity_gain_range: list[float] = field(default_factory=lambda: [0.3, 2.0])
    linearise_every: int = 50
    log_every: int = 1


@dataclass
class EvaluateConfig:
    run: str | None = None
    policy: str = "final"
    score: Any = None
    drop_unknown: bool | None = None
    episodes: int = 10
    out: str | None = None
    video: bool = False
    video_fps: int = 25
    video_width: int = 480
    video_height: int = 360
    camera: str = "player"
    audio_rate: int = 22050
    window_s: float = 0.05
    seed: int = 0
    threads: int = 1
    progress: bool = True


def drumkit_options(env_cfg: Any) -> dict[str, Any]:
    """:class:`DrumKitConfig` options from an ``env=drumkit`` config or a partial mapping of its keys (missing keys
    take :class:`DrumEnvConfig`'s defaults; ``pads`` -> ``kit``; ``name`` / ``kind`` dropped)."""
    from dataclasses import asdict

    from omegaconf import DictConfig, OmegaConf

    given = OmegaConf.to_container(env_cfg, resolve=True) if isinstance(env_cfg, DictConfig) else dict(env_cfg)
    valid = sorted(DrumEnvConfig.__dataclass_fields__)
    unknown = sorted(set(given) - set(valid))
    if unknown:
        raise ValueError(f"unknown drumkit env option(s) {unknown}; valid: {valid}")
    data = {**asdict(DrumEnvConfig()), **given}
    data.pop("name", None)
    for key in NEURAL_ENV_KEYS:
        data.pop(key, None)
    kind = data.pop("kind", "drumkit")
    if kind != "drumkit":
        raise ValueError(f"env.kind must be 'drumkit' for a drumming run, got {kind!r}; use env=drumkit")
    pads = data.pop("pads", None)
    data["kit"] = None if pads is None else {"pads": pads, "dof": int(data.get("dof", 7))}
    for key in _TUPLE_KEYS:
        data[key] = tuple(data[key])
    if data.get("random_pads") is not None:
        data["random_pads"] = tuple(data["random_pads"])
    if data.get("note_map") is not None:
        data["note_map"] = {k: tuple(v) for k, v in data["note_map"].items()}
    return data


def _extended_root(cs) -> type:
    """The currently registered ``base_config`` schema plus ``score`` (falls back to blend_rl.config.Config)."""
    from omegaconf import OmegaConf

    base = None
    try:
        node = cs.load("base_config.yaml").node
        base = OmegaConf.get_type(node)
    except Exception:  # nothing registered yet, or a plain dict node
        base = None
    if not isinstance(base, type) or not hasattr(base, "__dataclass_fields__"):
        from blend_rl.config import Config

        base = Config
    if "score" in base.__dataclass_fields__:
        return base
    # Any: a path string on the command line, or an inline list of [time_s, pad, velocity] notes.
    return make_dataclass("DrumRootConfig", [("score", Any, field(default=None))], bases=(base,))


def register_drum_configs(cs) -> None:
    """Register the drum schemas in the ConfigStore ``cs``: call it after every other ``base_config`` store."""
    cs.store(name="base_config", node=_extended_root(cs))
    cs.store(group="schema/env", name="drumkit", node=DrumEnvConfig)
    cs.store(group="schema/algo", name="trajopt", node=TrajOptConfig)
    cs.store(name="evaluate_schema", node=EvaluateConfig)
