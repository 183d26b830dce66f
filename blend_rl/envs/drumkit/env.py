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

Observation and reward
----------------------
The observation (arm state, joint targets, stick tip, the upcoming notes) is described in
:mod:`blend_rl.envs.drumkit.observation`, the reward terms (``promp``, ``vaj``, ``hit``, ``wrong``, and
``info["pad_reward_terms"]``, the same reward split by pad) in :mod:`blend_rl.envs.drumkit.rewards`; every option,
with its default, is a field of :class:`~blend_rl.envs.drumkit.config.DrumKitConfig`.

Episodes end with ``truncated=True`` (a time limit) at ``count_in_s + last onset + tail_s``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from blend_rl.envs.drumkit.config import DEFAULT_REWARD_WEIGHTS, REWARD_TERMS, DrumKitConfig, make_config
from blend_rl.envs.drumkit.hits import Hit, HitDetector
from blend_rl.envs.drumkit.kinematics import joint_limits
from blend_rl.envs.drumkit.observation import ObservationMixin
from blend_rl.envs.drumkit.render import PLAYER_CAMERA, make_renderer, player_camera
from blend_rl.envs.drumkit.rewards import PadDensity, RewardTermsMixin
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


class DrumKitEnv(RewardTermsMixin, ObservationMixin, gym.Env):
    """Barrett WAM drumming env; clocks, actions and episodes: the module docstring; spaces and reward: the modules
    observation and rewards.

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
        cfg = make_config(config, overrides)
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
        self._densities: list[tuple[int, PadDensity]] = []
        if self.skills is not None:
            for pad, promps in self.skills.promps.items():
                if pad in self._pad_index:
                    density = PadDensity(promps, self.skills.with_velocities, int(cfg.promp_grid))
                    self._densities.append((self._pad_index[pad], density))

        # --- spaces ---
        self.action_space = spaces.Box(-1.0, 1.0, (dof,), dtype=np.float32)
        obs_dim = self._make_observation_space(cfg, dof, n_pads)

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
        # Per-pad shares of the hit / wrong / promp terms (see pad_reward_terms in blend_rl.envs.drumkit.rewards).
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

    # ------------------------------------------------------------------------------------------------ render

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            cfg = self.config
            self._renderer = make_renderer(self.model, int(cfg.render_height), int(cfg.render_width))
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
