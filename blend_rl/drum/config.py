"""Structured-config schemas of the drumming runs, registered by :func:`register_drum_configs`.

* ``schema/env/drumkit`` (:class:`DrumEnvConfig`): ``conf/env/drumkit.yaml``. Its env options (:data:`RUN_OPTIONS`)
  take their defaults from :class:`blend_rl.envs.drumkit.config.DrumKitConfig` (:func:`_env`: each default is
  written once, on DrumKitConfig), except the few a run plays differently (written here, each with why); plus the
  run's own keys.
* ``schema/algo/trajopt`` (:class:`TrajOptConfig`): trajectory optimisation, ``conf/algo/trajopt.yaml``.
* ``evaluate_schema`` (:class:`EvaluateConfig`): the root of ``conf/evaluate.yaml`` (``python evaluate.py``).
* ``base_config`` again, extended by the top-level key ``score`` (the score a drum run plays: a MIDI / JSON
  file path or an inline list; ``python train.py experiment=drum_trajopt score=<file.mid>``). The extension
  is built on whatever ``base_config`` is registered when this runs, so call it last.

Like :mod:`blend_rl.config`, each key's default and comment (``#:`` lines above the field, shown by
``train.py --help``) live on its schema field; a conf/ file sets only what it changes. The module imports nothing
heavy (``train.py --help`` stays fast).
"""

from __future__ import annotations

import copy
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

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


def _env(name: str) -> Any:
    """A :class:`DrumEnvConfig` field whose default is DrumKitConfig's ``name`` (tuples as lists: YAML has none)."""
    kit_field = DrumKitConfig.__dataclass_fields__[name]
    default = kit_field.default_factory() if kit_field.default is MISSING else kit_field.default
    metadata = {"env_default": True}
    if isinstance(default, (tuple, list, dict)):
        value = list(default) if isinstance(default, tuple) else default
        return field(default_factory=lambda: copy.deepcopy(value), metadata=metadata)
    return field(default=default, metadata=metadata)


@dataclass
class DrumEnvConfig:
    """``schema/env/drumkit``: the run's label and builder, ``pads``, the DrumKitConfig options a run sets
    (:data:`RUN_OPTIONS`; ``= _env(...)``: the env's own default) and the neural pipeline's :data:`NEURAL_ENV_KEYS`.

    A type here may narrow DrumKitConfig's ``Any`` (which also takes per-joint sequences and objects); otherwise it is
    the env's (tuples as lists). ``tests/test_drum_config.py`` holds the two to that.
    """

    #: label of this env in metrics.json and reports
    name: str = "drumkit"
    #: env builder: drumkit (blend_rl/DrumKit-v0, blend_rl/envs/drumkit/env.py)
    kind: str = "drumkit"
    #: arm version: 7 (full WAM) or 4 (no wrist)
    dof: int = _env("dof")
    #: kit pads [{name, pos: [x, y, z], radius, thickness}, ...]; null = snare + tom default kit
    pads: list[dict[str, Any]] | None = None
    #: control rate [Hz]: joint targets are held for 1000 / control_hz physics steps of 1 ms
    control_hz: float = _env("control_hz")
    #: largest joint-target change per control step [rad] (drum_trajopt: 0.5, drum_sac: 0.2)
    max_delta: float = _env("max_delta")
    #: lead time before the score's first beat (score time 0) to get into position [s]
    count_in_s: float = _env("count_in_s")
    #: the performance goes on this long after the last onset [s]
    tail_s: float = _env("tail_s")
    #: stroke ProMPs (python -m blend_rl.drum.fit_skills); relative: cwd, else the repository (the env's own default,
    #: none, leaves the ProMP reward term at 0)
    skills: str | None = "data/drum/skills.pt"
    #: MIDI note map {pad: [note numbers]}; null = General MIDI (snare 37/38/40, toms 41-50)
    note_map: dict[str, list[int]] | None = _env("note_map")
    #: drop score notes on pads the kit lacks instead of refusing the score
    drop_unknown: bool = _env("drop_unknown")
    #: scores with onsets closer than this (any pads) are refused: the fastest re-strike [s]
    min_gap_s: float = _env("min_gap_s")
    #: hit detector: contact-free time on a pad before a new onset counts [s]
    refractory_s: float = _env("refractory_s")
    #: impact speeds [m/s] mapped to MIDI velocity 1 and 127 (linear in between; 3 m/s: the fastest stroke the arm
    #: plays cleanly, see blend_rl/envs/drumkit/hits.py)
    speed_range: list[float] = _env("speed_range")
    #: env reward's Eq. 6.2 alpha (reported as eval/env/vaj; the optimiser uses algo.vaj_alpha)
    vaj_alpha: float = _env("vaj_alpha")
    #: env reward: a hit this close to a note's onset can be credited to it [s]
    hit_tolerance_s: float = _env("hit_tolerance_s")
    #: video frame width [px] of a run's TensorBoard eval/video (smaller than the env's 480; evaluate.py films at its
    #: own video_width)
    render_width: int = 320
    #: video frame height [px] (smaller than the env's 360, as render_width)
    render_height: int = 240
    #: shadow map size of a run's videos (<= 1024 keeps headless EGL/OSMesa rendering fast; the env's own is 256)
    shadow_size: int = 512
    #: model camera a run's videos are rendered from (side, as before the env's free "player" camera, its default;
    #: evaluate.py films with its own camera)
    camera: str = "side"
    # --- the learned policy (experiment=drum_sac, drum_blend); trajectory optimisation ignores these ---
    #: delta: target += action * max_delta; absolute: action = posture in ready +- action_range
    action_mode: str = _env("action_mode")
    #: absolute mode: half-width of the posture box around the ready posture [rad] (null: joint limits)
    action_range: float | None = _env("action_range")
    #: K: upcoming notes in the observation (time until onset, pad one-hot, velocity / 127)
    n_upcoming: int = _env("n_upcoming")
    #: time-until-onset features are clipped to [0, horizon_s] [s]
    horizon_s: float = _env("horizon_s")
    #: also observe the last passed note (time since its onset, pad, velocity): the follow-through
    recent_note: bool = _env("recent_note")
    #: arm features as (x - ready posture) / typical spread (0.5 rad, 5 rad/s, 0.3 m, 3 m/s)
    obs_scaling: bool = _env("obs_scaling")
    #: env reward = sum of weight * term (envs/drumkit/rewards.py)
    reward_weights: dict[str, float] = _env("reward_weights")
    #: clip each pad's ProMP log-density below at this value (null: Eq. 6.1 unclipped)
    promp_floor: float | None = _env("promp_floor")
    #: hit term exp(-(dt / hit_sigma_s)^2) of a credited hit [s]
    hit_sigma_s: float = _env("hit_sigma_s")
    #: if set, the hit term also *= exp(-((v - v_note) / velocity_sigma)^2) (MIDI units)
    velocity_sigma: float | None = _env("velocity_sigma")
    #: wrong term per uncredited hit while a note on another pad is open
    wrong_pad_penalty: float = _env("wrong_pad_penalty")
    #: wrong term per other uncredited hit
    extra_hit_penalty: float = _env("extra_hit_penalty")
    #: wrong term per note whose tolerance window passed without a credited hit
    miss_penalty: float = _env("miss_penalty")
    #: std of the Gaussian noise on the initial ready posture [rad]
    init_noise: float = _env("init_noise")
    #: training scores (random each episode): onsets in [0, random_duration_s) [s]
    random_duration_s: float = _env("random_duration_s")
    #: training scores: tempo range [bpm]
    random_bpm_range: list[float] = _env("random_bpm_range")
    #: training scores: MIDI velocity range
    random_velocity_range: list[int] = _env("random_velocity_range")
    #: training scores: subdivisions per beat to choose from (3 = triplets)
    random_grid: list[int] = _env("random_grid")
    #: training scores: probability that an onset is moved off the grid
    random_off_grid_prob: float = _env("random_off_grid_prob")
    #: training scores: probability that one pattern (alternation, doubles, runs of 3-4) is held for the whole score
    #: without rests
    random_sustain_prob: float = _env("random_sustain_prob")
    #: training scores: pads to use (null = every kit pad)
    random_pads: list[str] | None = _env("random_pads")
    # --- the neural pipeline: the reward split by pad (DrumKitEnv's info["pad_reward_terms"]) and the evaluation ---
    #: neural runs: sub-reward -> {pad reward term: weight}; each term's weights add up to 1 (empty: each env file
    #: spells out its whole split, YAML mappings merge into the default)
    subrewards: dict[str, dict[str, float]] = field(default_factory=dict)
    #: train on this sub-reward instead (null = the full reward; zero = the zero reward)
    subreward: str | None = None
    #: neural runs: seconds of the first validation score shown in TensorBoard's eval/video (0: none)
    eval_video_s: float = 4.0
    #: neural runs: onset matching window (+-) of the validation F1 and timing figures [s]
    eval_window_s: float = 0.05


#: Keys of DrumEnvConfig that configure the neural pipeline (training, evaluation), not DrumKitEnv.
NEURAL_ENV_KEYS = ("subrewards", "subreward", "eval_video_s", "eval_window_s")
#: The :class:`~blend_rl.envs.drumkit.config.DrumKitConfig` options a run sets under ``env.`` (DrumEnvConfig's order);
#: the env's other options are ``kit`` (a run writes ``pads``), ``score`` (the root key ``score``) and
#: :data:`ENV_DEFAULT_ONLY`.
RUN_OPTIONS = tuple(f.name for f in fields(DrumEnvConfig) if f.name in DrumKitConfig.__dataclass_fields__)
#: DrumKitConfig options a run cannot set (they keep the env's default): the kit comes as ``pads``, the score as the
#: root key ``score``; the rest are tuning knobs no experiment changes.
ENV_DEFAULT_ONLY = ("kit", "score", "vaj_source", "promp_outside", "promp_grid")
if sorted((*RUN_OPTIONS, *ENV_DEFAULT_ONLY)) != sorted(DrumKitConfig.__dataclass_fields__):  # a new env option
    raise RuntimeError(
        f"DrumKitConfig options {sorted(set(DrumKitConfig.__dataclass_fields__) - {*RUN_OPTIONS, *ENV_DEFAULT_ONLY})}"
        " are in neither DrumEnvConfig nor ENV_DEFAULT_ONLY of blend_rl/drum/config.py: add each to one"
    )
_TUPLE_KEYS = ("speed_range", "random_bpm_range", "random_velocity_range", "random_grid")


@dataclass
class TrajOptConfig:
    """``schema/algo/trajopt``: trajectory optimisation on the ProMP reward (blend_rl/drum/trajopt/)."""

    #: algorithm label in metrics.json
    name: str = "trajopt"
    #: optimiser steps for the whole score (L-BFGS stops earlier once it has stalled)
    iterations: int = 500
    #: lbfgs (strong-Wolfe line search) or adam
    optimizer: str = "lbfgs"
    #: step size: 1.0 for lbfgs; a few mrad (e.g. 0.003) for adam
    lr: float = 1.0
    #: L-BFGS curvature pairs kept
    history_size: int = 50
    #: Eq. 6.2: r_vaj = -(|v|^2 + |a|^2 + |j|^2) / vaj_alpha per control step
    vaj_alpha: float = 1.0e9
    #: score: one note's window scores the arm at a time; pad: Eq. 6.1 literally (sum over pads)
    windows: str = "score"
    #: feasibility: penalty per (Nm over the limit)^2 of the planned joint torques; 0 = off
    torque_weight: float = 1.0
    #: plan within this fraction of the actuator torque limits (the servos need headroom)
    torque_scale: float = 0.8
    #: feasibility: tip centre at least this high above a pad it passes over (outside strikes)
    clearance_mm: float = 10.0
    #: penalty per (mm below the clearance)^2; 0 = off
    clearance_weight: float = 1.0
    #: at each planned onset the planned tip is this far below the contact height (hits robustly)
    strike_depth_mm: float = 3.0
    #: penalty per (mm above strike depth)^2 at an onset; 0 = off
    strike_weight: float = 10.0
    #: +- around a planned onset where the pad, not the motors, stops the stick [s]
    strike_zone_s: float = 0.02
    #: start from the chosen ProMP's mean per note (promp) or the ready posture (ready)
    init: str = "promp"
    #: joint targets: inverse_dynamics (torque-limited), servo (gravity + velocity), none
    feedforward: str = "inverse_dynamics"
    #: play each (pad, ProMP) alone first: its contact delay and hit velocity
    calibrate: bool = True
    #: optimiser steps for each calibration stroke
    calibration_iterations: int = 60
    #: re-timing rounds at most (play, measure each note's error, shift its part of the plan)
    timing_iterations: int = 5
    #: stop re-timing once every note is hit within this [ms] (the detector's step is 1 ms)
    timing_tol_ms: float = 1.0
    #: a note's error is measured from the nearest hit on its pad within this [s]
    timing_window_s: float = 0.1
    #: in the same rounds, scale each note's stroke until its hit velocity matches the note's
    follow_velocity: bool = True
    #: ... and stop only once every note is also within this many MIDI velocity units
    velocity_tol: float = 5.0
    #: stroke gains allowed (1 = the ProMP style as planned; speed ~ proportional to it)
    velocity_gain_range: list[float] = field(default_factory=lambda: [0.3, 2.0])
    #: refresh the torque model (inertia, bias forces along the plan) every this many steps
    linearise_every: int = 50
    #: TensorBoard train/* scalars every this many optimiser steps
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
    take :class:`DrumEnvConfig`'s defaults, as a run's; ``pads`` -> ``kit``; ``name`` / ``kind`` dropped)."""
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

    @dataclass
    class DrumRootConfig(base):
        # Any: a path string on the command line, or an inline list of [time_s, pad, velocity] notes.
        #: the score to play: .mid / .json path (relative to the cwd) or inline [[time_s, pad, velocity], ...]
        score: Any = None

    return DrumRootConfig


def register_drum_configs(cs) -> None:
    """Register the drum schemas in the ConfigStore ``cs``: call it after every other ``base_config`` store."""
    cs.store(name="base_config", node=_extended_root(cs))
    cs.store(group="schema/env", name="drumkit", node=DrumEnvConfig)
    cs.store(group="schema/algo", name="trajopt", node=TrajOptConfig)
    cs.store(name="evaluate_schema", node=EvaluateConfig)
