"""Structured-config schemas of the drumming runs, registered by :func:`register_drum_configs`.

* ``schema/env/drumkit`` (:class:`DrumEnvConfig`): ``conf/env/drumkit.yaml``, generated from
  :class:`blend_rl.envs.drumkit.config.DrumKitConfig`: the options a run sets (:data:`RUN_OPTIONS`) with the env's
  types and defaults (each default is written once, on DrumKitConfig), plus the run's own keys.
* ``schema/algo/trajopt`` (:class:`TrajOptConfig`): trajectory optimisation, ``conf/algo/trajopt.yaml``.
* ``evaluate_schema`` (:class:`EvaluateConfig`): the root of ``conf/evaluate.yaml`` (``python evaluate.py``).
* ``base_config`` again, extended by the top-level key ``score`` (the score a drum run plays: a MIDI / JSON
  file path or an inline list; ``python train.py experiment=drum_trajopt score=<file.mid>``). The extension
  is built on whatever ``base_config`` is registered when this runs, so call it last.

Like :mod:`blend_rl.config`, the comments documenting each key live beside the key in the YAML files, and the
module imports nothing heavy (``train.py --help`` stays fast).
"""

from __future__ import annotations

import copy
from dataclasses import MISSING, dataclass, field, make_dataclass
from typing import Any, get_args, get_origin, get_type_hints

from blend_rl.envs.drumkit.config import DrumKitConfig

__all__ = [
    "ENV_DEFAULT_ONLY",
    "NEURAL_ENV_KEYS",
    "RUN_OPTIONS",
    "SKILLS_HINT",
    "DrumEnvConfig",
    "EvaluateConfig",
    "TrajOptConfig",
    "drumkit_options",
    "register_drum_configs",
]

#: The command that makes ``env.skills`` (stroke ProMPs), named by the messages about a missing or unreadable one.
SKILLS_HINT = "python -m blend_rl.drum.fit_skills --demos data/drum/demos.npz --out data/drum/skills.pt"


#: The :class:`~blend_rl.envs.drumkit.config.DrumKitConfig` options a run sets under ``env.`` (in the order of
#: ``conf/env/drumkit.yaml``). Each takes its type and its one default from DrumKitConfig; the env's other options
#: are ``kit`` (a run writes ``pads``), ``score`` (the root key ``score``) and :data:`ENV_DEFAULT_ONLY`.
RUN_OPTIONS = (
    "dof",
    "control_hz",
    "max_delta",
    "count_in_s",
    "tail_s",
    "skills",
    "note_map",
    "drop_unknown",
    "min_gap_s",
    "refractory_s",
    "speed_range",
    "vaj_alpha",
    "hit_tolerance_s",
    "render_width",
    "render_height",
    "shadow_size",
    "camera",
    "action_mode",
    "action_range",
    "n_upcoming",
    "horizon_s",
    "recent_note",
    "obs_scaling",
    "reward_weights",
    "promp_floor",
    "hit_sigma_s",
    "velocity_sigma",
    "wrong_pad_penalty",
    "extra_hit_penalty",
    "miss_penalty",
    "init_noise",
    "random_duration_s",
    "random_bpm_range",
    "random_velocity_range",
    "random_grid",
    "random_off_grid_prob",
    "random_sustain_prob",
    "random_pads",
)
#: DrumKitConfig options a run cannot set (they keep the env's default): the kit comes as ``pads``, the score as the
#: root key ``score``; the rest are tuning knobs no experiment changes.
ENV_DEFAULT_ONLY = ("kit", "score", "vaj_source", "promp_outside", "promp_grid")
#: Where a run's type is narrower than DrumKitConfig's ``Any`` (which also takes per-joint sequences, objects).
_RUN_TYPES: dict[str, Any] = {
    "max_delta": float,
    "action_range": float | None,
    "skills": str | None,
    "note_map": dict[str, list[int]] | None,
    "random_pads": list[str] | None,
}


def _schema_type(annotation: Any) -> Any:
    """DrumKitConfig's annotation as an OmegaConf type: tuples become lists (YAML has no tuples)."""
    if get_origin(annotation) is tuple:
        args = [a for a in get_args(annotation) if a is not Ellipsis]
        return list[args[0]] if args else list[Any]
    return annotation


def _run_field(name: str) -> tuple[str, Any, Any]:
    kit_field = DrumKitConfig.__dataclass_fields__[name]
    default = kit_field.default_factory() if kit_field.default is MISSING else kit_field.default
    typ = _RUN_TYPES.get(name, _schema_type(_KIT_TYPES[name]))
    if isinstance(default, (tuple, list, dict)):
        value = list(default) if isinstance(default, tuple) else default
        return name, typ, field(default_factory=lambda value=value: copy.deepcopy(value))
    return name, typ, field(default=default)


_KIT_TYPES = get_type_hints(DrumKitConfig)
if sorted((*RUN_OPTIONS, *ENV_DEFAULT_ONLY)) != sorted(_KIT_TYPES):  # a new env option: decide where it goes
    raise RuntimeError(
        f"DrumKitConfig options {sorted(set(_KIT_TYPES) - set(RUN_OPTIONS) - set(ENV_DEFAULT_ONLY))} are in neither "
        "RUN_OPTIONS nor ENV_DEFAULT_ONLY of blend_rl/drum/config.py (and conf/env/drumkit.yaml): add each to one"
    )

#: ``schema/env/drumkit``: :data:`RUN_OPTIONS` with DrumKitConfig's defaults, plus the run's own keys (its label,
#: the builder ``kind``, ``pads``, and the neural pipeline's :data:`NEURAL_ENV_KEYS`).
DrumEnvConfig = make_dataclass(
    "DrumEnvConfig",
    [
        ("name", str, field(default="drumkit")),
        ("kind", str, field(default="drumkit")),
        _run_field("dof"),
        ("pads", list[dict[str, Any]] | None, field(default=None)),
        *(_run_field(name) for name in RUN_OPTIONS[1:]),
        # neural runs: the reward split by pad (DrumKitEnv's info["pad_reward_terms"]) and the one to train on
        ("subrewards", dict[str, dict[str, float]], field(default_factory=dict)),
        ("subreward", str | None, field(default=None)),
        ("eval_video_s", float, field(default=4.0)),
        ("eval_window_s", float, field(default=0.05)),
    ],
)
DrumEnvConfig.__module__ = __name__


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
    take :class:`DrumEnvConfig`'s defaults, i.e. DrumKitConfig's; ``pads`` -> ``kit``; ``name`` / ``kind`` dropped)."""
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
