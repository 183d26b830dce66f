"""The options of ``blend_rl/DrumKit-v0``: :class:`DrumKitConfig` (every option with its one default), the reward
term names and default weights, and :func:`make_config` (a config, a mapping or keyword overrides -> a config).

Light on purpose (no MuJoCo, numpy or torch): the run schema of ``env=drumkit``
(:class:`blend_rl.drum.config.DrumEnvConfig`) is generated from :class:`DrumKitConfig`, and ``train.py --help``
imports it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["DEFAULT_REWARD_WEIGHTS", "DEFAULT_SPEED_RANGE", "REWARD_TERMS", "DrumKitConfig", "make_config"]

REWARD_TERMS: tuple[str, ...] = ("promp", "vaj", "hit", "wrong")
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {"promp": 1.0, "vaj": 1.0, "hit": 10.0, "wrong": 10.0}

#: Impact speeds [m/s] mapped to MIDI velocity 1 and 127 (clipped outside): 0.3 m/s is a barely audible
#: ghost note; 3 m/s is the fastest stroke the WAM plays cleanly under the drumming policy's rate bound (measured:
#: the loud ProMP stroke scaled 1.5x hits at 3.0 m/s, faster ones saturate the servos and land late), so the
#: kit's velocity curve spans what the arm can play, as an e-drum's is set to its drummer (it was 4 m/s, a human's
#: loud stroke, which left MIDI 94-127 out of the arm's reach).
DEFAULT_SPEED_RANGE: tuple[float, float] = (0.3, 3.0)


@dataclass
class DrumKitConfig:
    """Every option of :class:`DrumKitEnv`, with defaults (also accepted as a mapping or as keyword overrides)."""

    kit: Any = None  # KitSpec (or a mapping of KitSpec fields); None -> KitSpec(dof=dof) with the default pads
    dof: int = 7  # arm version, 7 or 4 (must equal kit.dof when a kit is given)
    control_hz: float = 100.0  # control rate; physics runs at 1 kHz, so 1000 / control_hz substeps per step
    max_delta: Any = 0.05  # max joint-target change per control step [rad], scalar or one per joint
    action_mode: str = "delta"  # "delta": target += a * max_delta; "absolute": a picks a posture in the action box
    action_range: Any = None  # absolute mode: box half-width around the ready posture [rad] (None: joint limits)
    count_in_s: float = 1.0  # performance time before the score's first beat (score time 0)
    tail_s: float = 0.5  # episode continues this long after the last onset
    n_upcoming: int = 4  # K: upcoming notes in the observation
    horizon_s: float = 2.0  # time-until-onset features are clipped to [0, horizon_s]
    obs_scaling: bool = False  # arm features as (x - ready) / typical spread: O(1) inputs for a network
    recent_note: bool = False  # also observe the last passed note (time since its onset, pad one-hot, velocity)
    score: Any = None  # fixed score: Score, inline spec or path for load_score; None -> random score each reset
    note_map: Any = None  # MIDI note map for score files (load_score's note_map)
    drop_unknown: bool = False  # drop score notes on pads the kit lacks instead of raising
    min_gap_s: float = 0.25  # minimum gap between onsets (validation and random generator)
    random_duration_s: float = 8.0  # random scores: onsets in [0, random_duration_s)
    random_bpm_range: tuple[float, float] = (60.0, 140.0)  # random scores: tempo range
    random_velocity_range: tuple[int, int] = (40, 127)  # random scores: MIDI velocity range
    random_grid: tuple[int, ...] = (1, 2, 3, 4)  # random scores: subdivisions per beat
    random_off_grid_prob: float = 0.15  # random scores: probability of an off-grid onset
    random_sustain_prob: float = 0.0  # random scores: probability of one pattern held for the whole score
    random_pads: Any = None  # random scores: pads to use; None -> all kit pads
    reward_weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_REWARD_WEIGHTS))  # term weights
    vaj_alpha: float = 1.0e9  # Eq. 6.2's alpha: vaj = -(vel^2 + acc^2 + jerk^2) / alpha
    vaj_source: str = "target"  # trajectory penalised by vaj: "target" (commanded joint targets) or "qpos" (measured)
    hit_tolerance_s: float = 0.1  # a hit within this of a note's onset can be credited to it
    hit_sigma_s: float = 0.02  # hit reward exp(-(dt / hit_sigma_s)^2)
    velocity_sigma: float | None = None  # if set, hit reward also *= exp(-((v - v_note) / velocity_sigma)^2)
    wrong_pad_penalty: float = 1.0  # per uncredited hit while a note on another pad is open
    extra_hit_penalty: float = 1.0  # per other uncredited hit
    miss_penalty: float = 1.0  # per note whose tolerance window passed without a credited hit
    skills: Any = None  # StrokeSkills or path to a saved one; None -> promp term is 0
    promp_outside: float = 0.0  # promp contribution of a pad outside any stroke window
    promp_floor: float | None = None  # clip each pad's log-density below at this value (None: no clip)
    promp_grid: int = 1000  # phase grid intervals for the tabulated ProMP marginals
    init_noise: float = 0.01  # std [rad] of Gaussian noise on the initial ready posture
    refractory_s: float = 0.030  # hit detector: min contact-free time on a pad before a new onset
    speed_range: tuple[float, float] = DEFAULT_SPEED_RANGE  # impact speeds [m/s] mapped to velocity 1 and 127
    render_width: int = 480  # rgb_array width [px]
    render_height: int = 360  # rgb_array height [px]
    shadow_size: int = 256  # shadow map size (small keeps CPU/EGL rendering fast)
    camera: str = "player"  # "player" (free camera behind and above the arm: pads apart) or a model camera ("side")


def make_config(config: DrumKitConfig | Mapping[str, Any] | None, overrides: Mapping[str, Any]) -> DrumKitConfig:
    if config is None:
        cfg = DrumKitConfig()
    elif isinstance(config, DrumKitConfig):
        cfg = dataclasses.replace(config)
    elif isinstance(config, Mapping):
        cfg = DrumKitConfig()
        overrides = {**dict(config), **dict(overrides)}
    else:
        raise TypeError(f"config must be a DrumKitConfig, a mapping or None, got {type(config).__name__}")
    names = {f.name for f in dataclasses.fields(DrumKitConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        # Worded like Python's own error: wrappers (TorchRL's GymEnv and its `frameskip`) match on it.
        raise TypeError(
            f"DrumKitEnv.__init__() got an unexpected keyword argument {unknown[0]!r} (unknown options: "
            f"{unknown}; valid DrumKitConfig options: {sorted(names)})"
        )
    return dataclasses.replace(cfg, **dict(overrides)) if overrides else cfg
