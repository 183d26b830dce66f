"""``blend_rl/DrumKit-v0``: a simulated Barrett WAM with a drumstick playing a drum score (thesis Chapter 6).

Clocks
------
*Performance time* starts at 0 on :meth:`DrumKitEnv.reset` (``data.time``); the score's first beat (score
time 0) comes ``count_in_s`` later, so ``score time = performance time - count_in_s``. Every time the env
reports (``env.unwrapped.hits``, ``info["hits"]``, ``info["score_time"]``) is in **score time**, matching
the notes of the un-shifted score (see :mod:`blend_rl.envs.drumkit.score`).

Actions
-------
``Box(-1, 1, (dof,))``. ``action_mode="delta"`` (default): a bounded change of the joint targets,
``target += action * max_delta`` (rad, per joint). ``"absolute"``: the action picks a posture in the action box
(``ready posture +- action_range``, within the joint limits; the joint limits when ``action_range`` is None) and
the target moves towards it by at most ``max_delta`` per step (the same rate bound; a learned policy then maps
the score phase to a posture instead of to its derivative, and exploration noise does not integrate into a
drift). Targets are clipped to the joint limits; the targets drive the position servos for ``1000 / control_hz``
physics steps of 1 ms (10 at the default 100 Hz).

Observation (float32, see :attr:`DrumKitEnv.obs_layout` for the slices)
----------------------------------------------------------------------
``[qpos (dof), qvel (dof), joint targets (dof), tip position (3), tip linear velocity (3),
K x (time until onset, pad one-hot (n_pads), target velocity / 127)]``. With ``obs_scaling`` the arm
features are centred on the ready posture (and its tip position) and divided by typical spreads (0.5 rad,
5 rad/s, 0.3 m, 3 m/s): O(1) inputs for a network. The joint targets are included
because the action integrates them: without them the observation would not be Markov. Upcoming notes are
the next ``K = n_upcoming`` notes with onset ``>=`` the current time, in time order (with ``recent_note``, one
more block: the last note whose onset has passed, its first entry the time *since* its onset, clipped the same
way, all zero before the first note: the follow-through of a stroke is then Markov too); their time until
onset is clipped to ``[0, horizon_s]``; slots past the score's end are all zero (an all-zero one-hot
marks them). Pad one-hots follow the kit's pad order.

Reward
------
``reward = sum_k weights[k] * info["reward_terms"][k]`` over the terms

* ``promp`` (Eq. 6.1): ``sum_j log sum_i exp(log p_j(i)(y_t | z_j(t)))`` over the kit pads ``j`` that
  have stroke skills, with ``y_t`` the arm state (joint positions, plus velocities when the skills use
  them) at the end of the control step and ``z_j(t)`` the phase of pad ``j``'s active stroke window
  (:func:`blend_rl.envs.drumkit.skills.stroke_phase`: the nearest upcoming-or-current note on that pad). A pad
  outside any window contributes ``promp_outside`` (0). No skills -> the term is 0. Densities are
  tabulated on a grid of ``promp_grid + 1`` phases at construction (nearest grid phase is used at run
  time, i.e. within ``window / (2 promp_grid)`` = 0.25 ms by default), so the per-step cost is a few small
  numpy ops; ``promp_floor`` optionally clips each pad's log-density from below.
* ``vaj`` (Eq. 6.2): ``-sum_joints(vel^2 + acc^2 + jerk^2) / vaj_alpha`` with backward finite differences
  at the control rate (zero velocity/acceleration history at reset) of the trajectory the policy
  optimises: the commanded joint targets (``vaj_source="target"``, default; the thesis's ``tr``) or the
  measured joint positions (``"qpos"``, which also charges the unavoidable jerk of every stick impact).
* ``hit``: for each detected hit on the pad of a not-yet-credited note with ``|t_hit - onset| <=
  hit_tolerance_s``: ``exp(-((t_hit - onset) / hit_sigma_s)^2)`` (times ``exp(-((v - v_note) /
  velocity_sigma)^2)`` if ``velocity_sigma`` is set). The nearest such note is credited, each note once.
* ``wrong`` (<= 0): ``-wrong_pad_penalty`` per uncredited hit while a note on another pad is open
  (within its tolerance window, not yet credited), ``-extra_hit_penalty`` per other uncredited hit, and
  ``-miss_penalty`` per note whose tolerance window ended without a credit (counted at the first control
  step after ``onset + hit_tolerance_s``; all still-open notes count as missed at the episode's end).

``info["pad_reward_terms"]`` splits the same reward by pad, **weighted** (they sum to the reward): ``vaj`` and,
per kit pad ``p``, ``promp_<p>`` (that pad's Eq. 6.1 share), ``hit_<p>`` (credits of notes on ``p``) and
``wrong_<p>`` (uncredited hits that landed on ``p``, wrong-pad or extra, and misses of notes on ``p``). A
per-pad subskill ("play the snare") trains on one pad's terms plus a share of ``vaj``
(``env.subrewards`` in ``conf/env/drumkit.yaml``).

Episodes end with ``truncated=True`` (a time limit) at ``count_in_s + last onset + tail_s``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from blend_rl.envs.drumkit.hits import DEFAULT_SPEED_RANGE, Hit, HitDetector
from blend_rl.envs.drumkit.kinematics import joint_limits
from blend_rl.envs.drumkit.score import Score, load_score, random_score
from blend_rl.envs.drumkit.wam import (
    TIMESTEP,
    KitSpec,
    build_model,
    pad_geom_ids,
    ready_posture,
    tip_geom_id,
    tip_site_id,
)

__all__ = ["DEFAULT_REWARD_WEIGHTS", "PLAYER_CAMERA", "REWARD_TERMS", "DrumKitConfig", "DrumKitEnv", "player_camera"]

REWARD_TERMS: tuple[str, ...] = ("promp", "vaj", "hit", "wrong")
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {"promp": 1.0, "vaj": 1.0, "hit": 10.0, "wrong": 10.0}
_LOG_2PI = math.log(2.0 * math.pi)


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


def _make_config(config: DrumKitConfig | Mapping[str, Any] | None, overrides: Mapping[str, Any]) -> DrumKitConfig:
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


def _as_kit(kit: Any, dof: int) -> KitSpec:
    if kit is None:
        return KitSpec(dof=dof)
    if isinstance(kit, KitSpec):
        spec = kit
    elif isinstance(kit, Mapping):
        spec = KitSpec(**{"dof": dof, **dict(kit)})
    else:
        raise TypeError(f"kit must be a KitSpec, a mapping of KitSpec fields or None, got {type(kit).__name__}")
    if spec.dof != dof:
        raise ValueError(f"kit.dof = {spec.dof} but config dof = {dof}; make them agree")
    return spec


def _headless_linux() -> bool:
    return (
        sys.platform.startswith("linux")
        and not os.environ.get("MUJOCO_GL", "").strip()
        and not os.environ.get("DISPLAY")
        and not os.environ.get("WAYLAND_DISPLAY")
    )


#: The free camera of ``camera="player"`` (:func:`player_camera`).
PLAYER_CAMERA = "player"


def player_camera(kit: KitSpec) -> mujoco.MjvCamera:
    """A free camera behind the arm (-x) and to its left, 45 degrees above the pads, aimed between the pads and
    the shoulder: every pad apart from the others and from the arm, the stick tip in view (480x360 frames)."""
    pads = np.array([p.pos for p in kit.pads], dtype=np.float64)
    centre = pads.mean(axis=0)
    spread = float(np.ptp(pads[:, :2], axis=0).max()) if len(pads) > 1 else 0.0
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0.75 * centre[0], centre[1], centre[2] + 0.05)
    cam.azimuth, cam.elevation = -45.0, -45.0
    cam.distance = 1.65 + 0.7 * spread  # 1.9 m for the two default pads; wider kits step back
    return cam


def _make_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """``mujoco.Renderer``, falling back to EGL on a headless Linux box where MUJOCO_GL was left unset.

    MuJoCo picks its GL backend when it is first imported (default GLFW, which needs a display). Setting
    ``MUJOCO_GL=egl`` (or ``osmesa``) before that import is the documented way; if nobody did and there is
    no display, the EGL context class is used for this renderer only (MuJoCo's module default is restored
    right after construction).
    """
    if not _headless_linux():
        return mujoco.Renderer(model, height, width)
    from mujoco.rendering.classic import gl_context

    try:
        from mujoco.egl import GLContext as EGLContext
    except (ImportError, OSError, AttributeError):
        return mujoco.Renderer(model, height, width)
    saved = getattr(gl_context, "GLContext", None)
    gl_context.GLContext = EGLContext
    try:
        return mujoco.Renderer(model, height, width)
    finally:
        gl_context.GLContext = saved


class _PadDensity:
    """Tabulated Eq. 6.1 inner term for one pad: log-sum-exp over its ProMPs on a phase grid."""

    def __init__(self, promps: Sequence[Any], with_velocities: bool, grid: int) -> None:
        import torch

        phases = torch.linspace(0.0, 1.0, grid + 1, dtype=torch.float64)
        means, inv_chols, consts = [], [], []
        for p in promps:
            p64 = p.to(dtype=torch.float64, device="cpu")
            mean, cov = p64.marginal(phases, with_velocities=with_velocities)
            try:
                chol = torch.linalg.cholesky(cov)
            except torch.linalg.LinAlgError as exc:
                raise ValueError(
                    "a stroke ProMP's marginal covariance is not positive definite on the phase grid; refit "
                    "it with a larger cov_reg or sigma_y"
                ) from exc
            eye = torch.eye(cov.shape[-1], dtype=torch.float64).expand_as(cov)
            inv_chols.append(torch.linalg.solve_triangular(chol, eye, upper=False))
            dim = cov.shape[-1]
            consts.append(-0.5 * dim * _LOG_2PI - chol.diagonal(dim1=-2, dim2=-1).log().sum(-1))
            means.append(mean)
        # (G, P, ...) so one grid index picks every ProMP's marginal with a single contiguous slice.
        self.mean = torch.stack(means, 1).numpy().copy()
        self.inv_chol = torch.stack(inv_chols, 1).numpy().copy()
        self.const = torch.stack(consts, 1).numpy().copy()
        self.grid = grid

    def __call__(self, y: np.ndarray, phase: float) -> float:
        g = int(phase * self.grid + 0.5)
        g = 0 if g < 0 else (self.grid if g > self.grid else g)
        white = np.einsum("pij,pj->pi", self.inv_chol[g], y - self.mean[g])
        lp = self.const[g] - 0.5 * np.einsum("pi,pi->p", white, white)
        if lp.shape[0] == 1:
            return float(lp[0])
        m = float(lp.max())
        return m + math.log(float(np.exp(lp - m).sum()))


class DrumKitEnv(gym.Env):
    """Barrett WAM drumming env; see the module docstring for clocks, spaces, reward and episodes.

    Construct with ``DrumKitEnv(config=DrumKitConfig(...), render_mode=None, **overrides)`` or
    ``gym.make("blend_rl/DrumKit-v0", **options)`` (after ``import blend_rl``). Every option is a field of
    :class:`DrumKitConfig` (defaults there); the ones that shape the reward and the score:

    Reward terms (``info["reward_terms"]``; ``reward = sum_k reward_weights[k] * term_k``):

    * ``reward_weights``: ``{"promp": 1, "vaj": 1, "hit": 10, "wrong": 10}`` by default; a term left out weighs 0.
    * ``promp`` (Eq. 6.1, stroke-skill log-density): ``skills`` (a saved ``StrokeSkills`` path, e.g.
      ``data/drum/skills.pt``; None: the term is 0), ``promp_outside`` (a pad outside its stroke windows),
      ``promp_floor`` (clip each pad's log-density from below), ``promp_grid`` (phase grid of the tabulation).
    * ``vaj`` (Eq. 6.2, smoothness): ``vaj_alpha`` (divisor), ``vaj_source`` (``"target"``: the commanded joint
      targets, ``"qpos"``: the measured joints).
    * ``hit``: ``hit_tolerance_s`` (a hit this close to a note's onset can be credited to it), ``hit_sigma_s``
      (timing width of ``exp(-(dt / hit_sigma_s)^2)``), ``velocity_sigma`` (None, or also reward the MIDI velocity).
    * ``wrong`` (<= 0): ``wrong_pad_penalty`` (a hit on another pad while a note is open), ``extra_hit_penalty``
      (any other uncredited hit), ``miss_penalty`` (a note whose window passed without a credited hit).
    * hit detection: ``refractory_s`` (contact-free time before a new onset), ``speed_range`` (impact speeds
      mapped to velocity 1 and 127).

    Scores:

    * ``score``: a fixed score for every episode (a ``Score``, an inline ``[[time_s, pad, velocity], ...]`` list,
      or a ``.mid`` / ``.json`` path), or None: a fresh random score at every reset, drawn with ``random_duration_s``,
      ``random_bpm_range``, ``random_velocity_range``, ``random_grid`` (subdivisions per beat),
      ``random_off_grid_prob``, ``random_sustain_prob`` and ``random_pads`` (None: every kit pad).
    * ``reset(options={"score": spec})`` plays ``spec`` (anything :func:`load_score` takes) for that episode.
    * reading scores: ``note_map`` (MIDI note -> pad), ``drop_unknown`` (drop notes on pads the kit lacks instead
      of refusing the score), ``min_gap_s`` (the closest two onsets may be; also the random generator's).
    * the kit and timing: ``kit`` / ``dof`` (pads and arm), ``control_hz``, ``count_in_s``, ``tail_s``,
      ``n_upcoming`` and ``horizon_s`` (the notes the observation shows).

    Rendering (``render_mode="rgb_array"``): ``render_width`` x ``render_height`` frames from ``camera``
    (``"player"``: a free camera behind the arm and above it that shows every pad apart; ``"side"``: the model's
    camera from the robot's right, where pads in a row hide each other), ``shadow_size`` (the shadow map, kept low:
    headless EGL renders on the CPU).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        config: DrumKitConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__()
        cfg = _make_config(config, overrides)
        self.config = cfg
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode

        self.kit = _as_kit(cfg.kit, int(cfg.dof))
        self.dof = dof = self.kit.dof
        self.pad_names: tuple[str, ...] = self.kit.pad_names
        self._pad_index = {p: i for i, p in enumerate(self.pad_names)}
        n_pads = len(self.pad_names)

        n_sub = 1.0 / (float(cfg.control_hz) * TIMESTEP)
        if cfg.control_hz <= 0 or abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
            raise ValueError(
                f"control_hz must divide the 1 kHz physics rate (e.g. 50, 100, 200, 500), got {cfg.control_hz!r}"
            )
        self.n_substeps = int(round(n_sub))
        self.dt = self.n_substeps * TIMESTEP
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}

        self.max_delta = np.broadcast_to(np.asarray(cfg.max_delta, dtype=np.float64), (dof,)).copy()
        if not np.all(self.max_delta > 0):
            raise ValueError(f"max_delta must be > 0 rad (scalar or {dof} values), got {cfg.max_delta!r}")
        for name in ("count_in_s", "tail_s", "horizon_s", "hit_tolerance_s", "hit_sigma_s", "vaj_alpha"):
            if not float(getattr(cfg, name)) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(cfg, name)!r}")
        if cfg.hit_sigma_s <= 0 or cfg.vaj_alpha <= 0 or cfg.horizon_s <= 0:
            raise ValueError("hit_sigma_s, vaj_alpha and horizon_s must be > 0")
        if cfg.vaj_source not in ("target", "qpos"):
            raise ValueError(f"vaj_source must be 'target' or 'qpos', got {cfg.vaj_source!r}")
        self._vaj_target = cfg.vaj_source == "target"
        if int(cfg.n_upcoming) < 0:
            raise ValueError(f"n_upcoming must be >= 0, got {cfg.n_upcoming!r}")
        if cfg.random_pads is not None:
            foreign = sorted(set(cfg.random_pads) - set(self.pad_names))
            if foreign or not list(cfg.random_pads):
                raise ValueError(f"random_pads must be kit pads {list(self.pad_names)}, got {list(cfg.random_pads)}")
        weights = {**DEFAULT_REWARD_WEIGHTS, **dict(cfg.reward_weights or {})}
        unknown = sorted(set(weights) - set(REWARD_TERMS))
        if unknown:
            raise ValueError(f"unknown reward weight(s) {unknown}; terms are {list(REWARD_TERMS)}")
        self.reward_weights = {k: float(weights[k]) for k in REWARD_TERMS}
        self._w = tuple(self.reward_weights[k] for k in REWARD_TERMS)

        # --- physics ---
        self.model = build_model(self.kit)
        self.model.vis.quality.shadowsize = int(cfg.shadow_size)
        self.model.vis.global_.offwidth = max(int(self.model.vis.global_.offwidth), int(cfg.render_width))
        self.model.vis.global_.offheight = max(int(self.model.vis.global_.offheight), int(cfg.render_height))
        # The directional light's shadow map covers shadowclip x the model extent: a tighter frustum spends the
        # (small) map on the kit, which takes the speckles (shadow acne) off the floor.
        self.model.vis.map.shadowclip = 0.3
        cameras = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(self.model.ncam)]
        if cfg.camera != PLAYER_CAMERA and cfg.camera not in cameras:
            raise ValueError(f"camera must be {PLAYER_CAMERA!r} or a model camera {cameras}, got {cfg.camera!r}")
        self.data = mujoco.MjData(self.model)
        self._tip_site = tip_site_id(self.model)
        self._tip_geom = tip_geom_id(self.model)
        self.detector = HitDetector(
            pad_geom_ids(self.model), self._tip_geom, cfg.refractory_s, tuple(cfg.speed_range), model=self.model
        )
        limits = joint_limits(dof)
        self._q_lo = np.ascontiguousarray(limits[:, 0], dtype=np.float64)
        self._q_hi = np.ascontiguousarray(limits[:, 1], dtype=np.float64)
        self._ready = ready_posture(dof).astype(np.float64)
        if cfg.action_mode not in ("delta", "absolute"):
            raise ValueError(f"action_mode must be 'delta' or 'absolute', got {cfg.action_mode!r}")
        self._absolute = cfg.action_mode == "absolute"
        if cfg.action_range is None:
            lo, hi = self._q_lo, self._q_hi
        else:
            half = np.broadcast_to(np.asarray(cfg.action_range, dtype=np.float64), (dof,))
            if not np.all(half > 0):
                raise ValueError(f"action_range must be > 0 rad (scalar or {dof} values), got {cfg.action_range!r}")
            lo, hi = np.maximum(self._ready - half, self._q_lo), np.minimum(self._ready + half, self._q_hi)
        self._abs_center, self._abs_half = (lo + hi) / 2.0, (hi - lo) / 2.0
        self._renderer: mujoco.Renderer | None = None
        self._player: mujoco.MjvCamera | None = None

        # --- skills (promp term) ---
        self.skills = self._load_skills(cfg.skills)
        self._densities: list[tuple[int, _PadDensity]] = []
        if self.skills is not None:
            for pad, promps in self.skills.promps.items():
                if pad in self._pad_index:
                    density = _PadDensity(promps, self.skills.with_velocities, int(cfg.promp_grid))
                    self._densities.append((self._pad_index[pad], density))

        # --- spaces ---
        self.action_space = spaces.Box(-1.0, 1.0, (dof,), dtype=np.float32)
        self.K = K = int(cfg.n_upcoming)
        self._horizon = float(cfg.horizon_s)
        self._note_width = 2 + n_pads
        layout: dict[str, slice] = {}
        i = 0
        for name, size in (("qpos", dof), ("qvel", dof), ("target", dof), ("tip_pos", 3), ("tip_vel", 3)):
            layout[name] = slice(i, i + size)
            i += size
        layout["notes"] = slice(i, i + K * self._note_width)
        self._recent = bool(cfg.recent_note)
        n_recent = self._note_width if self._recent else 0
        layout["recent"] = slice(i + K * self._note_width, i + K * self._note_width + n_recent)
        self.obs_layout = layout
        self._n_arm = i
        obs_dim = i + K * self._note_width + n_recent
        # Generous finite bounds for the arm part (observations are clipped to them, so they always lie in
        # the space): joint limits +- 0.5 rad, 100 rad/s, targets within the limits, tip within 5 m, 50 m/s.
        low = np.zeros(obs_dim, dtype=np.float32)
        high = np.zeros(obs_dim, dtype=np.float32)
        low[layout["qpos"]], high[layout["qpos"]] = self._q_lo - 0.5, self._q_hi + 0.5
        low[layout["qvel"]], high[layout["qvel"]] = -100.0, 100.0
        low[layout["target"]], high[layout["target"]] = self._q_lo, self._q_hi
        low[layout["tip_pos"]], high[layout["tip_pos"]] = -5.0, 5.0
        low[layout["tip_vel"]], high[layout["tip_vel"]] = -50.0, 50.0
        self._arm_low = low[:i].copy()
        self._arm_high = high[:i].copy()
        # obs_scaling: the arm features as O(1) numbers around the ready posture (an MLP learns far better from
        # them than from raw radians, rad/s and metres of very different spreads).
        self._obs_scaling = bool(cfg.obs_scaling)
        if self._obs_scaling:
            d0 = mujoco.MjData(self.model)
            d0.qpos[:] = self._ready
            mujoco.mj_forward(self.model, d0)
            tip0 = d0.site_xpos[self._tip_site].copy()
            self._obs_offset = np.concatenate([self._ready, np.zeros(dof), self._ready, tip0, np.zeros(3)])
            self._obs_inv_scale = 1.0 / np.concatenate(
                [np.full(dof, 0.5), np.full(dof, 5.0), np.full(dof, 0.5), np.full(3, 0.3), np.full(3, 3.0)]
            )
            low[:i] = (low[:i] - self._obs_offset) * self._obs_inv_scale
            high[:i] = (high[:i] - self._obs_offset) * self._obs_inv_scale
        note_hi = np.ones(self._note_width, dtype=np.float32)
        note_hi[0] = float(cfg.horizon_s)
        low[layout["notes"]] = 0.0
        high[layout["notes"]] = np.tile(note_hi, K)
        if self._recent:
            low[layout["recent"]] = 0.0
            high[layout["recent"]] = note_hi
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

        # --- episode state (filled by reset) ---
        self.score: Score | None = None
        self._obs = np.zeros(obs_dim, dtype=np.float32)
        self._target = self._ready.copy()
        self._vel_prev = np.zeros(dof)
        self._acc_prev = np.zeros(dof)
        self._q_prev = self._ready.copy()
        self._tip_vel = np.zeros(6)
        self._steps = 0
        self._n_steps = 0
        self._fixed: Score | None = self._fixed_score() if cfg.score is not None else None
        self._set_score(self._fixed if self._fixed is not None else Score(()))

    # ------------------------------------------------------------------------------------------------ setup

    def _load_skills(self, skills: Any) -> Any:
        if skills is None:
            return None
        from blend_rl.envs.drumkit.skills import StrokeSkills

        if isinstance(skills, (str, os.PathLike)):
            skills = StrokeSkills.load(skills)
        if not isinstance(skills, StrokeSkills):
            raise TypeError(f"skills must be a StrokeSkills, a path to a saved one, or None; got {type(skills)}")
        if skills.dof != self.dof:
            raise ValueError(
                f"skills are for a {skills.dof}-dof arm but the env's arm has dof={self.dof}; make matching ones with "
                f"`python -m blend_rl.drum.teacher --dof {self.dof} --out data/drum/demos_{self.dof}dof.npz` and "
                f"`python -m blend_rl.drum.fit_skills --demos data/drum/demos_{self.dof}dof.npz --out "
                f"data/drum/skills_{self.dof}dof.pt`, then pass env.skills=data/drum/skills_{self.dof}dof.pt"
            )
        if not set(skills.pads) & set(self.pad_names):
            raise ValueError(
                f"skills cover pads {list(skills.pads)}, none of which is on the kit {list(self.pad_names)}"
            )
        return skills

    def _fixed_score(self) -> Score:
        cfg = self.config
        return load_score(
            cfg.score,
            note_map=cfg.note_map,
            kit_pads=self.pad_names,
            min_gap_s=cfg.min_gap_s,
            drop_unknown=cfg.drop_unknown,
        )

    def random_training_score(self, rng: np.random.Generator | None = None, name: str | None = None) -> Score:
        """A score from this env's training-score generator and limits (``random_*`` options), drawn from ``rng``
        (default: the env's own stream, as every episode without a fixed score does)."""
        cfg = self.config
        pads = tuple(cfg.random_pads) if cfg.random_pads is not None else self.pad_names
        return random_score(
            self.np_random if rng is None else rng,
            duration_s=cfg.random_duration_s,
            bpm_range=tuple(cfg.random_bpm_range),
            min_gap_s=cfg.min_gap_s,
            pads=pads,
            velocity_range=tuple(cfg.random_velocity_range),
            grid=tuple(cfg.random_grid),
            off_grid_prob=cfg.random_off_grid_prob,
            sustain_prob=cfg.random_sustain_prob,
            name=name,
        )

    def _set_score(self, score: Score) -> None:
        """Precompute per-score arrays (onsets, pads, the note-feature table, per-pad onset lists)."""
        cfg = self.config
        self.score = score
        notes = score.notes
        n = len(notes)
        self._onsets = np.array([nt.time_s for nt in notes], dtype=np.float64)
        self._onset_list = self._onsets.tolist()
        self._note_pad = [self._pad_index.get(nt.pad, -1) for nt in notes]
        self._note_vel = [nt.velocity for nt in notes]
        table = np.zeros((n + self.K, self._note_width), dtype=np.float64)
        for i, nt in enumerate(notes):
            table[i, 0] = nt.time_s
            if self._note_pad[i] >= 0:
                table[i, 1 + self._note_pad[i]] = 1.0
            table[i, -1] = nt.velocity / 127.0
        self._note_table = table
        self._note_valid = np.zeros(n + self.K, dtype=bool)
        self._note_valid[:n] = True
        # Per pad with skills: sorted onsets (score order is time order) for the stroke-window pointer.
        if self.skills is not None:
            self._pre, self._post = self.skills.pre_s, self.skills.post_s
            self._pad_onsets = [[nt.time_s for nt in notes if self._note_pad_of(nt) == j] for j, _ in self._densities]
        else:
            self._pad_onsets = []
        end = float(cfg.count_in_s) + (score.duration_s if n else 0.0) + float(cfg.tail_s)
        self._n_steps = max(1, int(math.ceil(end / self.dt - 1e-9)))

    def _note_pad_of(self, note: Any) -> int:
        return self._pad_index.get(note.pad, -1)

    # ------------------------------------------------------------------------------------------------ API

    @property
    def hits(self) -> list[Hit]:
        """All hits of the current episode, in score time."""
        return self.detector.hits

    @property
    def score_time(self) -> float:
        """Current score time (performance time minus count-in)."""
        return float(self.data.time) - float(self.config.count_in_s)

    @property
    def episode_steps(self) -> int:
        """Number of control steps of the current episode (the time limit)."""
        return self._n_steps

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        cfg = self.config
        options = options or {}
        if options.get("score") is not None:
            score = load_score(
                options["score"],
                note_map=cfg.note_map,
                kit_pads=self.pad_names,
                min_gap_s=cfg.min_gap_s,
                drop_unknown=cfg.drop_unknown,
            )
        elif self._fixed is not None:
            score = self._fixed
        else:
            score = self.random_training_score()
        self._set_score(score)

        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q0 = self._ready + (self.np_random.normal(0.0, cfg.init_noise, self.dof) if cfg.init_noise > 0 else 0.0)
        q0 = np.clip(q0, self._q_lo, self._q_hi)
        d.qpos[:] = q0
        d.qvel[:] = 0.0
        d.ctrl[:] = q0
        mujoco.mj_forward(m, d)
        self._target = q0.copy()
        self._q_prev = q0.copy()
        self._vel_prev = np.zeros(self.dof)
        self._acc_prev = np.zeros(self.dof)
        self.detector.reset()
        self._steps = 0
        n = len(score.notes)
        self._credited = [False] * n
        self._resolved = [False] * n  # credited or counted missed
        self._miss_ptr = 0  # first note whose tolerance window may still be open
        self._obs_ptr = 0  # first note with onset >= now
        self._win_ptr = [0] * len(self._pad_onsets)  # per skill pad: first note with onset + post >= now
        self._last_terms = {k: 0.0 for k in REWARD_TERMS}
        return self._observation(), {"score_time": self.score_time, "score_name": score.name}

    def step(self, action):
        cfg = self.config
        m, d = self.model, self.data
        # np.minimum/np.maximum with out=: np.clip costs ~10 us per call on arrays this small.
        a = np.array(action, dtype=np.float64).reshape(self.dof)
        np.maximum(a, -1.0, out=a)
        np.minimum(a, 1.0, out=a)
        target = self._target
        if self._absolute:
            # a in [-1, 1] -> a posture in the action box; the servo target moves towards it by <= max_delta.
            a *= self._abs_half
            a += self._abs_center
            a -= target
            np.maximum(a, -self.max_delta, out=a)
            np.minimum(a, self.max_delta, out=a)
        else:
            a *= self.max_delta
        target += a
        np.maximum(target, self._q_lo, out=target)
        np.minimum(target, self._q_hi, out=target)
        d.ctrl[:] = target

        count_in = float(cfg.count_in_s)
        detector = self.detector
        new_hits: list[Hit] = []
        step = mujoco.mj_step
        for _ in range(self.n_substeps):
            t = d.time
            step(m, d)
            if d.ncon:
                h = detector.step(d, t - count_in)
                if h:
                    new_hits.extend(h)
        mujoco.mj_forward(m, d)  # positions/velocities/sites of the state the agent now observes
        self._steps += 1
        now = d.time - count_in

        # --- hit / wrong terms ---
        r_hit = 0.0
        r_wrong = 0.0
        n_credit = n_wrong_pad = n_extra = n_missed = 0
        tol = float(cfg.hit_tolerance_s)
        # Per-pad shares of the hit / wrong / promp terms (see pad_reward_terms in the module docstring).
        n_pads = len(self.pad_names)
        pad_hit = [0.0] * n_pads
        pad_wrong = [0.0] * n_pads
        if new_hits:
            for h in new_hits:
                j = self._pad_index.get(h.pad, -1)
                gain = self._credit(h, tol)
                if gain is not None:
                    r_hit += gain
                    n_credit += 1
                    if j >= 0:
                        pad_hit[j] += gain
                elif self._other_pad_open(h, tol):
                    r_wrong -= cfg.wrong_pad_penalty
                    n_wrong_pad += 1
                    if j >= 0:
                        pad_wrong[j] -= cfg.wrong_pad_penalty
                else:
                    r_wrong -= cfg.extra_hit_penalty
                    n_extra += 1
                    if j >= 0:
                        pad_wrong[j] -= cfg.extra_hit_penalty
        truncated = self._steps >= self._n_steps
        onsets = self._onset_list
        n_notes = len(onsets)
        while self._miss_ptr < n_notes and (truncated or onsets[self._miss_ptr] + tol < now):
            i = self._miss_ptr
            if not self._resolved[i]:
                self._resolved[i] = True
                r_wrong -= cfg.miss_penalty
                n_missed += 1
                if self._note_pad[i] >= 0:
                    pad_wrong[self._note_pad[i]] -= cfg.miss_penalty
            self._miss_ptr += 1

        # --- vaj (Eq. 6.2) ---
        q = d.qpos.copy()
        tr = target.copy() if self._vaj_target else q
        inv_dt = 1.0 / self.dt
        vel = (tr - self._q_prev) * inv_dt
        acc = (vel - self._vel_prev) * inv_dt
        jerk = (acc - self._acc_prev) * inv_dt
        r_vaj = -float(vel @ vel + acc @ acc + jerk @ jerk) / cfg.vaj_alpha
        self._q_prev = tr
        self._vel_prev = vel
        self._acc_prev = acc

        # --- promp (Eq. 6.1) ---
        pad_promp = [0.0] * n_pads
        r_promp = self._promp_term(q, now, pad_promp) if self._densities else 0.0

        terms = {"promp": r_promp, "vaj": r_vaj, "hit": r_hit, "wrong": r_wrong}
        w = self._w
        reward = w[0] * r_promp + w[1] * r_vaj + w[2] * r_hit + w[3] * r_wrong
        pad_terms = {"vaj": w[1] * r_vaj}
        for j, pad in enumerate(self.pad_names):
            pad_terms[f"promp_{pad}"] = w[0] * pad_promp[j]
            pad_terms[f"hit_{pad}"] = w[2] * pad_hit[j]
            pad_terms[f"wrong_{pad}"] = w[3] * pad_wrong[j]
        info = {
            "reward_terms": terms,
            "pad_reward_terms": pad_terms,
            "hits": new_hits,
            "score_time": now,
            "events": {"credited": n_credit, "wrong_pad": n_wrong_pad, "extra": n_extra, "missed": n_missed},
        }
        self._last_terms = terms
        return self._observation(), float(reward), False, truncated, info

    # ------------------------------------------------------------------------------------------------ terms

    def _credit(self, hit: Hit, tol: float) -> float | None:
        """Credit ``hit`` to the nearest open note on its pad within ``tol``; return its reward or None."""
        pad = self._pad_index.get(hit.pad, -1)
        onsets = self._onset_list
        best, best_dt = -1, math.inf
        i = self._miss_ptr
        while i < len(onsets) and onsets[i] <= hit.time_s + tol:
            dt = abs(hit.time_s - onsets[i])
            if not self._resolved[i] and self._note_pad[i] == pad and dt <= tol and dt < best_dt:
                best, best_dt = i, dt
            i += 1
        if best < 0:
            return None
        self._resolved[best] = True
        self._credited[best] = True
        cfg = self.config
        gain = math.exp(-(((hit.time_s - onsets[best]) / cfg.hit_sigma_s) ** 2))
        if cfg.velocity_sigma:
            gain *= math.exp(-(((hit.velocity - self._note_vel[best]) / cfg.velocity_sigma) ** 2))
        return gain

    def _other_pad_open(self, hit: Hit, tol: float) -> bool:
        pad = self._pad_index.get(hit.pad, -1)
        onsets = self._onset_list
        i = self._miss_ptr
        while i < len(onsets) and onsets[i] <= hit.time_s + tol:
            if not self._resolved[i] and self._note_pad[i] != pad and abs(hit.time_s - onsets[i]) <= tol:
                return True
            i += 1
        return False

    def _promp_term(self, q: np.ndarray, now: float, per_pad: list[float] | None = None) -> float:
        """Eq. 6.1 at score time ``now``; the window rule of :func:`blend_rl.envs.drumkit.skills.stroke_phase`.

        ``per_pad`` (one slot per kit pad), when given, receives each pad's contribution."""
        cfg = self.config
        y = np.concatenate([q, self.data.qvel]) if self.skills.with_velocities else q
        pre, post = self._pre, self._post
        length = pre + post
        total = 0.0
        floor = cfg.promp_floor
        for k, (_, density) in enumerate(self._densities):
            ons = self._pad_onsets[k]
            p = self._win_ptr[k]
            while p < len(ons) and ons[p] + post < now:
                p += 1
            self._win_ptr[k] = p
            if p < len(ons) and now >= ons[p] - pre:
                lp = density(y, (now - (ons[p] - pre)) / length)
                if floor is not None and lp < floor:
                    lp = floor
            else:
                lp = cfg.promp_outside
            total += lp
            if per_pad is not None:
                per_pad[self._densities[k][0]] += lp
        return total

    # ------------------------------------------------------------------------------------------------ obs

    def _observation(self) -> np.ndarray:
        d = self.data
        obs = self._obs
        dof = self.dof
        obs[:dof] = d.qpos
        obs[dof : 2 * dof] = d.qvel
        obs[2 * dof : 3 * dof] = self._target
        obs[3 * dof : 3 * dof + 3] = d.site_xpos[self._tip_site]
        mujoco.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_SITE, self._tip_site, self._tip_vel, 0)
        obs[3 * dof + 3 : 3 * dof + 6] = self._tip_vel[3:]
        arm = obs[: self._n_arm]
        np.maximum(arm, self._arm_low, out=arm)
        np.minimum(arm, self._arm_high, out=arm)
        if self._obs_scaling:
            arm -= self._obs_offset
            arm *= self._obs_inv_scale
        if self.K or self._recent:
            now = d.time - float(self.config.count_in_s)
            onsets = self._onset_list
            p = self._obs_ptr
            while p < len(onsets) and onsets[p] < now:
                p += 1
            self._obs_ptr = p
        if self._recent:
            rec = self.obs_layout["recent"]
            if p > 0:
                row = self._note_table[p - 1].copy()
                row[0] = min(max(now - row[0], 0.0), self._horizon)
                obs[rec] = row
            else:
                obs[rec] = 0.0
        if self.K:
            block = self._note_table[p : p + self.K].copy()
            valid = self._note_valid[p : p + self.K]
            dt = block[:, 0] - now
            np.maximum(dt, 0.0, out=dt)
            np.minimum(dt, self._horizon, out=dt)
            dt[~valid] = 0.0
            block[:, 0] = dt
            obs[self.obs_layout["notes"]] = block.reshape(-1)
        return obs.copy()

    # ------------------------------------------------------------------------------------------------ render

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            cfg = self.config
            self._renderer = _make_renderer(self.model, int(cfg.render_height), int(cfg.render_width))
        camera = self.config.camera
        if camera == PLAYER_CAMERA:
            if self._player is None:
                self._player = player_camera(self.kit)
            camera = self._player
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
