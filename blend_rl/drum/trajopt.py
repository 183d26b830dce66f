"""Trajectory optimisation for a whole drum score on the ProMP reward (thesis Chapter 6, Eqs. 6.1-6.3).

What is optimised
-----------------
The *planned joint trajectory* ``x_k`` (``k = 0 .. n`` at the env's control rate, over count-in + score + tail;
``x_0`` is the ready posture, fixed) maximises, with torch autograd and L-BFGS (strong-Wolfe line search;
``optimizer="adam"`` is the alternative), initialised from the ProMP mean of the stroke chosen for each note
(``init="promp"``; smooth quintic blends between windows) or from the ready posture (``init="ready"``),

    J(x) = sum_k r_promp(x_k, k) + sum_k r_vaj(x, k)                   (Eq. 6.3, the thesis's objective)
           + torque + clearance + strike                               (feasibility terms, below)

* ``r_promp`` (Eq. 6.1): ``sum_j log sum_i exp(log p_j(i)(x_k | z_j(k)))`` over the pads ``j`` whose stroke
  window is active at step ``k`` (``i`` runs over the pad's ProMPs: soft / medium / loud). The ProMPs describe
  the *measured* joint positions of demonstrated strokes, so ``x`` is the motion the arm should make.
* ``r_vaj`` (Eq. 6.2): ``-(|v_k|^2 + |a_k|^2 + |j_k|^2) / vaj_alpha`` with backward differences of ``x`` at the
  control rate (zero velocity and acceleration before step 1, as in :class:`DrumKitEnv`).

The ProMPs know nothing about the motors or the geometry between strokes, and Eq. 6.3 alone gives plans the
arm cannot follow (a 0.57 rad shoulder swing between pads in 0.1 s needs ~3x J1's torque) or that skim a pad on
the way to the next one. Three penalties (each off with weight 0) keep the plan playable:

* ``torque``: ``-torque_weight * sum relu(|tau_k| - torque_scale * tau_max)^2`` [Nm^2] with
  ``tau_k = M(x_k) a_k + c(x_k, v_k)`` (MuJoCo's inertia and gravity/Coriolis forces along the plan, refreshed
  every ``linearise_every`` steps; central-difference accelerations). In a *strike zone* (``+-strike_zone_s``
  around a planned onset) the pad may supply any force along the tip's vertical, so the component of ``tau``
  along ``J_z^T`` is not charged there.
* ``clearance``: ``-clearance_weight * sum relu(clearance_mm - h)^2`` [mm^2] for the tip-centre height ``h``
  above the contact height of every pad the tip is over (smooth horizontal mask), except the pad's own strike
  zones.
* ``strike``: ``-strike_weight * sum_n relu(h_n + strike_depth_mm)^2`` with ``h_n`` the planned tip height
  over the note's pad at its planned onset: the plan aims ``strike_depth_mm`` *below* the surface (as the
  demonstrations' teacher did), so the stick meets the pad moving, at a well-defined time, instead of grazing it.

Windows
-------
Note ``n`` has the stroke window ``[onset_n + shift_n - pre_s, onset_n + shift_n + post_s]`` (``shift_n``: timing
compensation). ``windows="pad"`` applies the rule of :func:`~blend_rl.envs.drumkit.skills.stroke_phase` per pad --
Eq. 6.1 literally: where two pads' windows overlap (notes on different pads closer than ``pre_s + post_s``) both
densities are summed, which pulls the arm between the drums. ``windows="score"`` (default) applies the same rule
to the whole score: at each step only the nearest upcoming-or-current note (of any pad) scores the arm, so a
stroke keeps the arm until its follow-through ends and the next note's window takes over part-way through its
upswing. The two rules agree whenever consecutive notes are at least ``pre_s + post_s`` apart.

Joint targets (what the position servos get)
--------------------------------------------
Targets are held for a control interval (as in :class:`DrumKitEnv`), so each is computed at the interval's
middle, ``x_m = (x_k + x_k+1) / 2``, ``v_m = (x_k+1 - x_k) / dt``, ``a_m`` (central differences of ``v``):
``u_k = x_m + (tau + kv v_m) / kp`` with the servo gains ``kp, kv``, so that the servo force
``kp (u - q) - kv qdot`` equals ``tau`` when the arm is on the plan. ``feedforward="inverse_dynamics"``
(default): ``tau`` = MuJoCo inverse dynamics of ``(x_m, v_m, a_m)`` without contacts, clipped to the torque
limits, with ``a_m = 0`` in strike zones (the pad, not the motors, reverses the stick). ``"servo"``: gravity and
Coriolis only (the law the demonstrations were recorded with). ``"none"``: ``u_k = x_m`` (the arm then lags and
sags so much that most strokes miss). Targets are clipped to the joint limits.

Playing, calibration and re-timing
----------------------------------
The targets are played in :class:`~blend_rl.envs.drumkit.env.DrumKitEnv` (no initial noise, ``max_delta`` large
enough that no action is clipped); hits come from its hit detector, in score time. The stick still meets the
pad a few ms off the planned onset, so:

1. *Stroke calibration* (``calibrate=true``): every (pad, ProMP) is planned and played alone, once; its contact
   delay and hit velocity are recorded. Each note gets the ProMP whose calibrated hit velocity is nearest its
   velocity (that ProMP's mean initialises the note), and ``shift_n = -delay``. Without calibration the pad's
   ProMPs are taken as ordered soft to loud and split the velocity range evenly.
2. The whole score is optimised once.
3. *Re-timing rounds* (at most ``timing_iterations``): play, match each note with the nearest hit on its pad
   within ``timing_window_s``, and play that note's part of the plan earlier by the error: the plan is resampled
   at ``t + delta(t)`` (:func:`retime_plan`, a smooth monotone time warp through the notes' ``delta_n``). It stops
   once every note is hit within ``timing_tol_ms``; the best round (most matched notes net of extra and wrong-pad
   hits, then lowest mean |error|) is kept. A time warp of a fixed plan moves its contact times almost exactly by
   the warp, which re-optimising with shifted windows does not (the optimum moves in other ways too).
4. *Dynamics* (``follow_velocity=true``, in the same rounds): the ProMPs know three stroke styles, the score
   asks for any velocity. Each note's stroke is scaled by a gain ``g_n`` (:func:`scale_strokes`: the plan's
   excursion from a smooth path through the contact postures, ``x' = b + g (x - b)``, held at ``g_n`` over the
   note's downstroke), which scales its impact speed almost in proportion (measured on single strokes: ``g``
   0.5 / 1 / 1.5 hit at 0.5 / 1 / 1.4-1.55x the style's speed, until the torque limits and the rate bound
   saturate it). The note's style is the loudest at or below its velocity that a gain of at most
   ``STYLE_SCALE_UP`` brings there (else the nearest, see :func:`choose_styles`); ``g_n`` starts at the target
   speed (:func:`~blend_rl.envs.drumkit.hits.velocity_to_speed` of the note's velocity) over the style's
   calibrated speed, and every round multiplies it by target over measured speed (clipped to
   ``velocity_gain_range``; a note the gain lost goes back to its best gain). Before each play, gains above 1
   are toned down wherever they make the targets outrun the rate bound (``env.max_delta``) more often than the
   unscaled plan does: loud notes in fast passages stay as loud as the arm can play them on time. Re-timing
   stops once every note is also within ``velocity_tol`` MIDI units; the best round is chosen on timing plus
   ``VELOCITY_MS`` ms per MIDI unit of mean velocity error.

Nothing here depends on a particular score: the same loop runs for any score the kit can play.

Files
-----
:func:`save_trajectory` writes ``trajectory.npz`` (arrays ``targets`` ``(n, dof)`` -- what is played --, ``plan``
``(n + 1, dof)``, ``shifts`` (effective onset shift per note [s]) and a JSON ``meta`` string with the score, kit,
control period, count-in, tail, chosen styles, stroke gains and settings); :func:`load_trajectory` reads and checks it
(:class:`TrajectoryError` otherwise).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch

from blend_rl.drum.config import TrajOptConfig
from blend_rl.drum.metrics import DEFAULT_WINDOW_S, evaluate_performance
from blend_rl.envs.drumkit.hits import Hit, velocity_to_speed
from blend_rl.envs.drumkit.kinematics import DH_ROWS, TOOL_D_4DOF, joint_limits
from blend_rl.envs.drumkit.score import Note, Score, load_score
from blend_rl.envs.drumkit.skills import StrokeSkills, stroke_phase, stroke_phases_by_pad
from blend_rl.envs.drumkit.wam import TIP_RADIUS, ready_posture, tip_site_id
from blend_rl.paths import REPO as _REPO  # noqa: F401  (kept importable: older callers read drum.trajopt._REPO)
from blend_rl.paths import resolve_path

__all__ = [
    "FORMAT",
    "DrumSetup",
    "Performance",
    "PlanProblem",
    "TrajOptResult",
    "TrajOptSettings",
    "TrajectoryError",
    "TRAIN_HINT",
    "StoredTrajectory",
    "calibrate_strokes",
    "choose_styles",
    "initial_plan",
    "kit_dict",
    "load_trajectory",
    "optimise_plan",
    "optimise_score",
    "play_targets",
    "rate_bounded",
    "retime_plan",
    "save_trajectory",
    "scale_strokes",
    "servo_targets",
    "tip_position_torch",
]

FORMAT = "blend_rl.drum.trajectory.v1"
TRAIN_HINT = "python train.py experiment=drum_trajopt score=<file.mid>"
SKILLS_HINT = "python -m blend_rl.drum.fit_skills --demos data/drum/demos.npz --out data/drum/skills.pt"
#: When choosing the best re-timing round: one MIDI unit of mean velocity error weighs as much as this many ms of
#: mean timing error (a note 10 units off is as bad as 1 ms late: timing decides whether a note counts at all).
VELOCITY_MS = 0.1
#: follow_velocity: a note takes the loudest stroke style at or below its velocity if scaling that style's impact
#: speed up by at most this reaches it (see choose_styles).
STYLE_SCALE_UP = 1.6


class TrajectoryError(ValueError):
    """A trajectory file that cannot be used (missing, corrupt, made for another kit)."""


# ------------------------------------------------------------------------------------------------ settings


@dataclass
class TrajOptSettings(TrajOptConfig):
    """Trajectory optimisation settings: the schema of ``conf/algo/trajopt.yaml`` (keys documented there), validated.

    The fields are inherited from :class:`blend_rl.drum.config.TrajOptConfig`, so the config schema and the runtime
    settings cannot drift apart.
    """

    def __post_init__(self) -> None:
        choices = {"optimizer": ("lbfgs", "adam"), "windows": ("score", "pad"), "init": ("promp", "ready"),
                   "feedforward": ("inverse_dynamics", "servo", "none")}  # fmt: skip
        for key, valid in choices.items():
            if getattr(self, key) not in valid:
                raise ValueError(f"algo.{key} must be one of {list(valid)}, got {getattr(self, key)!r}")
        for key in ("iterations", "calibration_iterations", "history_size", "log_every", "linearise_every"):
            if int(getattr(self, key)) < (0 if "iterations" in key else 1):
                raise ValueError(f"algo.{key} must be >= {0 if 'iterations' in key else 1}, got {getattr(self, key)!r}")
        if int(self.timing_iterations) < 0:
            raise ValueError(f"algo.timing_iterations must be >= 0, got {self.timing_iterations!r}")
        for key in ("lr", "vaj_alpha", "timing_tol_ms", "timing_window_s", "torque_scale"):
            if not float(getattr(self, key)) > 0:
                raise ValueError(f"algo.{key} must be > 0, got {getattr(self, key)!r}")
        for key in ("torque_weight", "clearance_mm", "clearance_weight", "strike_depth_mm", "strike_weight",
                    "strike_zone_s"):
            if not float(getattr(self, key)) >= 0:
                raise ValueError(f"algo.{key} must be >= 0, got {getattr(self, key)!r}")
        if not float(self.velocity_tol) > 0:
            raise ValueError(f"algo.velocity_tol must be > 0 (MIDI units), got {self.velocity_tol!r}")
        gr = list(self.velocity_gain_range)
        if len(gr) != 2 or not 0 < float(gr[0]) <= 1.0 <= float(gr[1]):
            raise ValueError(f"algo.velocity_gain_range must be [low, high] with 0 < low <= 1 <= high (1 = the "
                             f"stroke as planned), got {self.velocity_gain_range!r}")

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> TrajOptSettings:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in dict(cfg).items() if k in names})


# ------------------------------------------------------------------------------------------------ kinematics


def tip_position_torch(q: torch.Tensor, dof: int, stick_length: float) -> torch.Tensor:
    """Stick-tip centre ``(..., 3)`` for joint angles ``(..., dof)``: the DH chain of
    :func:`blend_rl.envs.drumkit.kinematics.tip_position`, in torch (differentiable).

    Each DH row ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` is applied to the columns of the running rotation
    directly (no 3x3 products), which keeps the whole plan's kinematics cheap enough for every optimiser step.
    """
    shape = q.shape[:-1] + (3,)
    c0 = q.new_zeros(shape)
    c1 = q.new_zeros(shape)
    c2 = q.new_zeros(shape)
    c0[..., 0] = 1.0
    c1[..., 1] = 1.0
    c2[..., 2] = 1.0
    pos = q.new_zeros(shape)
    for i, (a, alpha, d) in enumerate(DH_ROWS[:dof]):
        ct, st = torch.cos(q[..., i : i + 1]), torch.sin(q[..., i : i + 1])
        c0, c1 = ct * c0 + st * c1, ct * c1 - st * c0  # rot @ Rz(theta)
        pos = pos + a * c0 + d * c2
        ca, sa = math.cos(alpha), math.sin(alpha)
        c1, c2 = ca * c1 + sa * c2, ca * c2 - sa * c1  # rot @ Rx(alpha)
    reach = stick_length + (TOOL_D_4DOF if dof == 4 else 0.0)
    return pos + reach * c2


# ------------------------------------------------------------------------------------------------ setup


def _style_names(skills_path: Path | None, skills: StrokeSkills) -> dict[str, list[str]]:
    """Per pad, names of its ProMPs: the fit's ``styles`` (JSON sidecar ``skills.fit.json`` or ``skills.json``
    next to ``skills.pt``) or ``promp<i>``."""
    names: list[str] | None = None
    if skills_path is not None:
        for sidecar in (skills_path.with_suffix(".fit.json"), skills_path.with_suffix(".json")):
            try:
                names = [str(n) for n in json.loads(sidecar.read_text()).get("styles", [])]
            except (OSError, ValueError, AttributeError, TypeError):
                names = None
            if names:
                break
    out = {}
    for pad, lst in skills.promps.items():
        out[pad] = names if names and len(names) == len(lst) else [f"promp{i}" for i in range(len(lst))]
    return out


class DrumSetup:
    """The kit, the stroke skills and a :class:`DrumKitEnv` to play trajectories in.

    Args:
        env_options: :class:`~blend_rl.envs.drumkit.env.DrumKitConfig` options (``skills`` may be a path; a
            relative path that does not exist from the working directory is looked up in the repository).
        render: build the env with ``render_mode="rgb_array"`` (for videos).
    """

    def __init__(self, env_options: Mapping[str, Any], render: bool = False) -> None:
        from blend_rl.envs.drumkit.env import DrumKitEnv

        opts = dict(env_options)
        skills = opts.get("skills")
        self.skills_path: Path | None = None
        if skills is None:
            raise ValueError(f"env.skills is not set: trajectory optimisation needs stroke ProMPs; make them with "
                             f"`{SKILLS_HINT}`")  # fmt: skip
        if isinstance(skills, (str, os.PathLike)):
            path = resolve_path(skills)
            if not path.is_file():
                raise ValueError(f"stroke skills file {path} does not exist; make it with `{SKILLS_HINT}`")
            try:
                skills = StrokeSkills.load(path)
            except Exception as exc:  # pickle/zip/format errors: all mean "not a usable skills file"
                raise ValueError(f"cannot read stroke skills {path} ({exc}); remake it with `{SKILLS_HINT}`") from exc
            self.skills_path = path
        opts["skills"] = skills
        opts["init_noise"] = 0.0  # the plan starts exactly at the ready posture
        opts["score"] = None  # every play passes its score to reset()
        self.env = DrumKitEnv(opts, render_mode="rgb_array" if render else None)
        self.skills: StrokeSkills = self.env.skills
        self.kit = self.env.kit
        self.dof = self.env.dof
        self.pads = self.env.pad_names
        self.dt = float(self.env.dt)
        self.count_in_s = float(self.env.config.count_in_s)
        self.tail_s = float(self.env.config.tail_s)
        self.model = self.env.model
        self._data = mujoco.MjData(self.model)
        self.tip_site = tip_site_id(self.model)
        self.kp = self.model.actuator_gainprm[: self.dof, 0].copy()
        self.kv = -self.model.actuator_biasprm[: self.dof, 2].copy()
        limits = joint_limits(self.dof)
        self.q_lo, self.q_hi = limits[:, 0].astype(np.float64), limits[:, 1].astype(np.float64)
        self.ready = np.clip(ready_posture(self.dof).astype(np.float64), self.q_lo, self.q_hi)
        self.style_names = _style_names(self.skills_path, self.skills)
        force = np.abs(self.model.actuator_forcerange[: self.dof, 1]).astype(np.float64)
        self.force_limit = np.where(force > 0, force, np.inf)  # actuator torque limits [Nm] (inf: unlimited)
        # Pad geometry for the clearance / strike terms: centre xy, contact height of the tip centre, reach.
        self.pad_geometry = {p.name: (float(p.pos[0]), float(p.pos[1]), float(p.pos[2]) + TIP_RADIUS,
                                      float(p.radius) + TIP_RADIUS) for p in self.kit.pads}  # fmt: skip
        self.playable_pads = tuple(p for p in self.pads if p in self.skills.promps)

    def load_score(self, spec: Any) -> Score:
        """A score validated for this kit (the env's note map, minimum gap and unknown-note policy)."""
        cfg = self.env.config
        score = load_score(spec, note_map=cfg.note_map, kit_pads=self.pads, min_gap_s=cfg.min_gap_s,
                           drop_unknown=cfg.drop_unknown)  # fmt: skip
        lacking = sorted({n.pad for n in score.notes} - set(self.playable_pads))
        if lacking:
            raise ValueError(f"score {score.name!r} uses pad(s) {lacking} that have no stroke ProMPs (skills cover "
                             f"{list(self.skills.pads)}); refit them with `{SKILLS_HINT}`")  # fmt: skip
        return score

    def n_steps(self, score: Score) -> int:
        """Control steps of a performance of ``score`` (the env's episode length)."""
        end = self.count_in_s + score.duration_s + self.tail_s
        return max(1, int(math.ceil(end / self.dt - 1e-9)))

    def close(self) -> None:
        self.env.close()


# ------------------------------------------------------------------------------------------------ objective


class PlanProblem:
    """The objective (module docstring) for one score and one set of window shifts, on a plan of ``n + 1`` steps
    (``x_0`` = ready posture, fixed). ``x`` passed to :meth:`terms` is the free part ``(n, dof)`` (steps 1..n).
    """

    def __init__(self, setup: DrumSetup, score: Score, shifts: np.ndarray, settings: TrajOptSettings) -> None:
        self.setup = setup
        self.score = score
        self.settings = settings
        skills = setup.skills
        self.n = n = setup.n_steps(score)
        self.dt = setup.dt
        self.x0 = torch.as_tensor(setup.ready, dtype=torch.float64)
        self.onsets = np.array([nt.time_s for nt in score.notes], dtype=np.float64) + np.asarray(shifts, np.float64)
        self.note_pads = [nt.pad for nt in score.notes]
        times = np.arange(1, n + 1, dtype=np.float64) * self.dt - setup.count_in_s  # score time of steps 1..n
        self.times = times
        pre, post = skills.pre_s, skills.post_s
        groups: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        if settings.windows == "score":
            phase, active, idx = stroke_phase(times, self.onsets, pre, post)
            for pad in skills.pads:
                sel = active & np.array([self.note_pads[i] == pad if i >= 0 else False for i in idx], dtype=bool)
                groups[pad] = (np.nonzero(sel)[0], phase[sel], idx[sel])
        else:
            by_pad = stroke_phases_by_pad(times, self.onsets, self.note_pads, skills.pads, pre, post)
            for pad, (phase, active, idx) in by_pad.items():
                groups[pad] = (np.nonzero(active)[0], phase[active], idx[active])
        # Strike zones (|t - planned onset| <= strike_zone_s): contact is intended there, so the pad's clearance
        # does not apply, and the pad may supply any force along the tip's vertical (see the torque term).
        zone = np.abs(times[:, None] - self.onsets[None, :]) <= float(settings.strike_zone_s)  # (n, notes)
        self.in_zone = torch.as_tensor(zone.any(1) if zone.size else np.zeros(n, bool))[:-1]  # steps 1..n-1
        self.clear_mask = {}
        for pad in setup.pad_geometry:
            mine = np.array([p == pad for p in self.note_pads], dtype=bool)
            busy = zone[:, mine].any(1) if mine.any() else np.zeros(n, bool)
            self.clear_mask[pad] = torch.as_tensor(~busy)
        # Strike: the tip at each planned onset (linear interpolation between the neighbouring steps).
        pos = (self.onsets + setup.count_in_s) / self.dt  # fractional step index (full plan indexing)
        k0 = np.clip(np.floor(pos).astype(np.int64), 0, n - 1)
        self.strike_k0 = torch.as_tensor(k0)
        self.strike_w = torch.as_tensor(np.clip(pos - k0, 0.0, 1.0))
        self.strike_pad = [setup.pad_geometry[p] for p in self.note_pads]
        self.torque_max = torch.as_tensor(setup.force_limit * float(settings.torque_scale))
        self.inertia: torch.Tensor | None = None  # (n - 1, dof, dof) and (n - 1, dof): see linearise()
        self.bias: torch.Tensor | None = None
        self.entries: list[dict[str, Any]] = []
        self.vel = skills.with_velocities
        for pad, (steps, phases, notes) in groups.items():
            if steps.size == 0:
                continue
            z = torch.as_tensor(phases, dtype=torch.float64)
            means, inv, const = [], [], []
            for p in skills.promps[pad]:
                p64 = p.to(dtype=torch.float64, device="cpu")
                mean, cov = p64.marginal(z, with_velocities=self.vel)
                chol = torch.linalg.cholesky(cov)
                eye = torch.eye(cov.shape[-1], dtype=torch.float64).expand_as(cov)
                inv.append(torch.linalg.solve_triangular(chol, eye, upper=False))
                log_det = chol.diagonal(dim1=-2, dim2=-1).log().sum(-1)
                const.append(-0.5 * cov.shape[-1] * math.log(2 * math.pi) - log_det)
                means.append(mean)
            self.entries.append({"pad": pad, "steps": torch.as_tensor(steps), "note": notes, "phase": phases,
                                 "mean": torch.stack(means, 1), "inv": torch.stack(inv, 1),
                                 "const": torch.stack(const, 1)})  # fmt: skip

    def full(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.x0[None], x], 0)

    def linearise(self, x: np.ndarray) -> None:
        """Joint-space inertia ``M(x_k)`` and bias forces ``c(x_k, v_k)`` (gravity, Coriolis) along the free plan
        ``x`` (n, dof), for the torque term ``tau_k = M_k a_k + c_k`` (MuJoCo, contacts off)."""
        full = np.concatenate([self.setup.ready[None], np.asarray(x, dtype=np.float64)], 0)
        m, d, dof = self.setup.model, self.setup._data, self.setup.dof
        inertia = np.zeros((self.n - 1, dof, dof))
        bias = np.zeros((self.n - 1, dof))
        vertical = np.zeros((self.n - 1, dof))
        mat = np.zeros((m.nv, m.nv))
        jac = np.zeros((3, m.nv))
        site = self.setup.tip_site
        saved = m.opt.disableflags
        m.opt.disableflags = saved | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        try:
            for k in range(1, self.n):
                d.qpos[:dof] = full[k]
                d.qvel[:dof] = (full[k + 1] - full[k - 1]) / (2 * self.dt)
                mujoco.mj_forward(m, d)
                mujoco.mj_fullM(m, d, mat)
                inertia[k - 1] = mat[:dof, :dof]
                bias[k - 1] = d.qfrc_bias[:dof]
                mujoco.mj_jacSite(m, d, jac, None, site)
                vertical[k - 1] = jac[2, :dof]
        finally:
            m.opt.disableflags = saved
        self.inertia = torch.as_tensor(inertia)
        self.bias = torch.as_tensor(bias)
        # Unit generalised-force direction of a vertical force on the tip (J_z^T normalised): in strike zones the
        # pad may supply torque along it, so only the remainder counts against the motors' limits.
        norm = np.linalg.norm(vertical, axis=1, keepdims=True)
        self.vertical = torch.as_tensor(np.where(norm > 1e-9, vertical / np.maximum(norm, 1e-9), 0.0))

    def terms(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """The objective's terms, summed over the plan (all rewards: penalties are <= 0): ``promp`` (Eq. 6.1),
        ``vaj`` (Eq. 6.2), ``torque``, ``clearance``, ``strike``; the objective is their sum."""
        full = self.full(x)
        promp = x.new_zeros(())
        if self.vel:
            vel = torch.diff(full, dim=0) / self.dt  # velocity of steps 1..n (backward difference)
            states = torch.cat([x, vel], -1)
        else:
            states = x
        for e in self.entries:
            y = states[e["steps"]]  # (E, D)
            white = torch.einsum("epij,epj->epi", e["inv"], y[:, None, :] - e["mean"])
            lp = e["const"] - 0.5 * (white * white).sum(-1)  # (E, P)
            promp = promp + torch.logsumexp(lp, dim=1).sum()
        ext = torch.cat([self.x0[None], self.x0[None], full], 0)
        v = torch.diff(ext, dim=0) / self.dt
        a = torch.diff(v, dim=0) / self.dt
        j = torch.diff(a, dim=0) / self.dt
        vaj = -((v[2:] ** 2).sum() + (a[1:] ** 2).sum() + (j**2).sum()) / float(self.settings.vaj_alpha)
        st = self.settings
        out = {"promp": promp, "vaj": vaj}
        # Feasibility terms (not in Eq. 6.3; weight 0 switches each off):
        if st.torque_weight > 0 and self.n > 1:
            if self.inertia is None:
                self.linearise(x.detach().numpy())
            acc = (full[2:] - 2 * full[1:-1] + full[:-2]) / self.dt**2  # central, steps 1..n-1
            tau = torch.einsum("kij,kj->ki", self.inertia, acc) + self.bias
            along = (tau * self.vertical).sum(-1, keepdim=True) * self.vertical
            tau = torch.where(self.in_zone[:, None], tau - along, tau)
            over = torch.relu(tau.abs() - self.torque_max)
            out["torque"] = -float(st.torque_weight) * (over**2).sum()
        else:
            out["torque"] = x.new_zeros(())
        if st.clearance_weight > 0 or st.strike_weight > 0:
            dof, length = self.setup.dof, self.setup.kit.stick_length
            tip = tip_position_torch(full, dof, length)  # (n + 1, 3)
            clear = x.new_zeros(())
            for pad, (cx, cy, cz, reach) in self.setup.pad_geometry.items():
                dxy = torch.sqrt((tip[1:, 0] - cx) ** 2 + (tip[1:, 1] - cy) ** 2 + 1e-12)
                near = torch.sigmoid((reach + 0.01 - dxy) / 0.005)  # ~1 over the pad (+1 cm), ~0 beyond
                height_mm = (tip[1:, 2] - cz) * 1e3
                gap = torch.relu(float(st.clearance_mm) - height_mm) * near
                clear = clear + (gap[self.clear_mask[pad]] ** 2).sum()
            out["clearance"] = -float(st.clearance_weight) * clear
            strike = x.new_zeros(())
            if len(self.strike_pad):
                z = tip[self.strike_k0, 2] * (1 - self.strike_w) + tip[self.strike_k0 + 1, 2] * self.strike_w
                cz = torch.as_tensor([g[2] for g in self.strike_pad], dtype=z.dtype)
                strike = (torch.relu((z - cz) * 1e3 + float(st.strike_depth_mm)) ** 2).sum()
            out["strike"] = -float(st.strike_weight) * strike
        else:
            out["clearance"] = x.new_zeros(())
            out["strike"] = x.new_zeros(())
        return out


def initial_plan(problem: PlanProblem, styles: Sequence[int], init: str = "promp") -> np.ndarray:
    """Free plan (n, dof) to start from: ready posture, or the chosen ProMP's mean inside each note's window
    (the note with the nearest onset where windows overlap) joined by linear interpolation (then held)."""
    n, dof = problem.n, problem.setup.dof
    x0 = problem.setup.ready
    if init == "ready":
        return np.tile(x0, (n, 1))
    known = np.full((n + 1, dof), np.nan)
    known[0] = x0
    dist = np.full(n + 1, np.inf)
    skills = problem.setup.skills
    for e in problem.entries:
        steps = e["steps"].numpy()
        for s, note, ph in zip(steps, e["note"], e["phase"], strict=False):
            d = abs(problem.times[s] - problem.onsets[note])
            if d < dist[s + 1]:
                dist[s + 1] = d
                promp = skills.promps[e["pad"]][int(styles[note])]
                known[s + 1] = promp.mean_trajectory(torch.tensor(float(ph), dtype=promp.dtype)).numpy()
    have = np.nonzero(~np.isnan(known[:, 0]))[0]
    out = known.copy()
    # Gaps between windows: a quintic smoothstep (zero velocity and acceleration at both ends) from the last
    # known posture to the next; after the last window the posture is held.
    for a, b in zip(have[:-1], have[1:], strict=False):
        if b - a > 1:
            tau = (np.arange(a + 1, b) - a) / (b - a)
            s = tau**3 * (10 - 15 * tau + 6 * tau**2)
            out[a + 1 : b] = known[a] + s[:, None] * (known[b] - known[a])
    out[have[-1] + 1 :] = known[have[-1]]
    return out[1:]


def optimise_plan(
    problem: PlanProblem,
    x_init: np.ndarray,
    iterations: int,
    settings: TrajOptSettings,
    on_iteration: Callable[[int, dict[str, float]], None] | None = None,
) -> tuple[np.ndarray, list[dict[str, float]]]:
    """Maximise Eq. 6.3 from ``x_init`` for ``iterations`` optimiser steps; returns (plan, per-step terms)."""
    x = torch.tensor(np.asarray(x_init, dtype=np.float64), requires_grad=True)

    def make_optimizer():
        if settings.optimizer == "lbfgs":
            return torch.optim.LBFGS([x], lr=float(settings.lr), max_iter=1, max_eval=25,
                                     history_size=int(settings.history_size), line_search_fn="strong_wolfe",
                                     tolerance_grad=1e-12, tolerance_change=1e-15)  # fmt: skip
        return torch.optim.Adam([x], lr=float(settings.lr))

    opt = make_optimizer()
    uses_dynamics = settings.torque_weight > 0
    if uses_dynamics:
        problem.linearise(x.detach().numpy())

    def closure():
        opt.zero_grad()
        t = problem.terms(x)
        loss = -sum(t.values())
        loss.backward()
        return loss

    history: list[dict[str, float]] = []
    prev = math.inf
    stall = 0
    for it in range(int(iterations)):
        opt.step(closure)
        with torch.no_grad():
            t = problem.terms(x)
        rec = {k: float(v) for k, v in t.items()}
        rec["objective"] = sum(rec.values())
        rec["loss"] = -rec["objective"]
        history.append(rec)
        if on_iteration is not None:
            on_iteration(it, rec)
        if not math.isfinite(rec["loss"]):
            raise FloatingPointError("trajectory optimisation diverged (non-finite objective); lower algo.lr")
        # L-BFGS stops making progress long before the budget on easy plans: stop when it has stalled.
        stall = stall + 1 if abs(prev - rec["loss"]) <= 1e-10 * max(1.0, abs(rec["loss"])) else 0
        prev = rec["loss"]
        if uses_dynamics and (it + 1) % int(settings.linearise_every) == 0 and it + 1 < int(iterations):
            # The torque term is linear in the accelerations around the plan it was linearised at: refresh it
            # (a new objective, so L-BFGS's curvature history starts over).
            problem.linearise(x.detach().numpy())
            opt = make_optimizer()
            stall = 0
            prev = math.inf
            continue
        if settings.optimizer == "lbfgs" and stall >= 3:
            break
    return x.detach().numpy().copy(), history


# ------------------------------------------------------------------------------------------------ servo targets


def servo_targets(
    setup: DrumSetup,
    plan: np.ndarray,
    mode: str = "inverse_dynamics",
    onsets: Sequence[float] = (),
    zone_s: float = 0.0,
) -> np.ndarray:
    """Joint targets ``(n, dof)`` for the full plan ``(n + 1, dof)`` (see the module docstring).

    ``onsets`` (planned, score time) and ``zone_s``: within ``zone_s`` of a planned onset the inverse dynamics
    leave out the acceleration term (the pad, not the motors, reverses the stick there).
    """
    plan = np.asarray(plan, dtype=np.float64)
    mid = 0.5 * (plan[1:] + plan[:-1])
    vel = np.diff(plan, axis=0) / setup.dt
    if mode == "none":
        return np.clip(mid, setup.q_lo, setup.q_hi)
    acc = np.gradient(vel, setup.dt, axis=0) if len(vel) > 1 else np.zeros_like(vel)
    m, d, dof = setup.model, setup._data, setup.dof
    force = np.abs(m.actuator_forcerange[:dof, 1])
    force = np.where(force > 0, force, np.inf)
    targets = np.empty_like(mid)
    t_mid = (np.arange(mid.shape[0]) + 0.5) * setup.dt - setup.count_in_s
    on = np.asarray(list(onsets), dtype=np.float64)
    in_zone = (np.abs(t_mid[:, None] - on[None, :]) <= zone_s).any(1) if on.size and zone_s > 0 else np.zeros(
        mid.shape[0], bool)
    saved = m.opt.disableflags
    m.opt.disableflags = saved | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)  # free-space dynamics: no pad forces
    try:
        for k in range(mid.shape[0]):
            d.qpos[:dof] = mid[k]
            d.qvel[:dof] = vel[k]
            if mode == "servo":
                mujoco.mj_forward(m, d)
                tau = d.qfrc_bias[:dof]
            else:
                d.qacc[:dof] = 0.0 if in_zone[k] else acc[k]
                mujoco.mj_inverse(m, d)
                tau = np.clip(d.qfrc_inverse[:dof], -force, force)
            targets[k] = mid[k] + (tau + setup.kv * vel[k]) / setup.kp
    finally:
        m.opt.disableflags = saved
    return np.clip(targets, setup.q_lo, setup.q_hi)


# ------------------------------------------------------------------------------------------------ playing


@dataclass
class Performance:
    """What one play of a trajectory produced (times in score time)."""

    hits: list[Hit]
    reward_terms: dict[str, float]  # env reward terms summed over the episode
    episode_return: float
    clipped_steps: int  # control steps whose target change exceeded env.max_delta (then clipped)
    qpos: np.ndarray  # (n, dof) joint positions after each control step


def play_episode(
    env,
    score: Score,
    act: Callable[[int, np.ndarray], tuple[np.ndarray, bool]],
    on_step: Callable[[int, Any], None] | None = None,
    expected_steps: int | None = None,
) -> Performance:
    """Reset ``env`` on ``score`` and play it to the time limit: ``act(k, obs) -> (action, flagged)`` chooses each
    action (``flagged`` steps are counted in ``clipped_steps``); ``on_step(k, env)`` is called after the reset
    (``k = -1``) and after every control step. With ``expected_steps`` an episode of another length is refused."""
    obs, _ = env.reset(options={"score": score})
    n = env.episode_steps
    if expected_steps is not None and n != expected_steps:
        raise RuntimeError(f"env episode has {n} steps, expected {expected_steps}")
    if on_step is not None:
        on_step(-1, env)
    sums = dict.fromkeys(("promp", "vaj", "hit", "wrong"), 0.0)
    total, flagged = 0.0, 0
    qpos = np.empty((n, env.dof))
    for k in range(n):
        a, flag = act(k, obs)
        flagged += int(flag)
        obs, reward, _, truncated, info = env.step(a)
        total += reward
        for key, v in info["reward_terms"].items():
            sums[key] = sums.get(key, 0.0) + float(v)
        qpos[k] = env.data.qpos[: env.dof]
        if on_step is not None:
            on_step(k, env)
        if truncated:
            qpos = qpos[: k + 1]
            break
    if expected_steps is not None and len(qpos) != expected_steps:
        raise RuntimeError("env truncated the episode early")
    return Performance(list(env.hits), sums, float(total), flagged, qpos)


def play_targets(
    setup: DrumSetup,
    score: Score,
    targets: np.ndarray,
    on_step: Callable[[int, Any], None] | None = None,
) -> Performance:
    """Play ``targets`` (n, dof) in the setup's env on ``score``; ``on_step(k, env)`` is called after reset
    (``k = -1``) and after every control step."""
    env = setup.env
    n = setup.n_steps(score)
    targets = np.asarray(targets, dtype=np.float64)
    if targets.shape != (n, setup.dof):
        raise ValueError(f"targets have shape {targets.shape}, but this score needs ({n}, {setup.dof}) at "
                         f"{1 / setup.dt:g} Hz, count-in {setup.count_in_s:g} s, tail {setup.tail_s:g} s")
    prev = setup.ready.copy()
    max_delta = env.max_delta

    def act(k: int, _obs: np.ndarray) -> tuple[np.ndarray, bool]:
        nonlocal prev
        a = (targets[k] - prev) / max_delta
        clipped = bool(np.any(np.abs(a) > 1.0 + 1e-9))
        a = np.clip(a, -1.0, 1.0)
        prev = np.clip(prev + a * max_delta, setup.q_lo, setup.q_hi)
        return a, clipped

    return play_episode(env, score, act, on_step, expected_steps=n)


def _note_hits(score: Score, hits: Sequence[Hit], window: float) -> list[Hit | None]:
    """Per note: the nearest unclaimed hit on its pad within ``window`` (nearest pairs first), or None."""
    out: list[Hit | None] = [None] * len(score.notes)
    pairs = sorted(
        (abs(h.time_s - nt.time_s), i, j)
        for i, nt in enumerate(score.notes)
        for j, h in enumerate(hits)
        if h.pad == nt.pad and abs(h.time_s - nt.time_s) <= window
    )
    used: set[int] = set()
    for _, i, j in pairs:
        if out[i] is None and j not in used:
            out[i] = hits[j]
            used.add(j)
    return out


# ------------------------------------------------------------------------------------------------ calibration


def calibrate_strokes(setup: DrumSetup, settings: TrajOptSettings) -> dict[str, list[dict[str, Any]]]:
    """Plan and play every (pad, ProMP) once, alone: ``{pad: [{"delay_ms", "velocity"}, ...]}``.

    ``delay_ms`` is the contact time minus the planned onset (None if the stroke missed), ``velocity`` the hit
    velocity and ``speed`` the impact speed [m/s] (None if missed).
    """
    out: dict[str, list[dict[str, Any]]] = {}
    probe = dict(settings.__dict__)
    probe["init"] = "promp"
    probe_settings = TrajOptSettings(**probe)
    for pad in setup.playable_pads:
        out[pad] = []
        for i in range(len(setup.skills.promps[pad])):
            score = Score((Note(0.0, pad, 64),), name=f"calibration_{pad}_{i}")
            problem = PlanProblem(setup, score, np.zeros(1), probe_settings)
            x, _ = optimise_plan(problem, initial_plan(problem, [i]), settings.calibration_iterations, probe_settings)
            plan = problem.full(torch.as_tensor(x)).numpy()
            targets = servo_targets(setup, plan, settings.feedforward, problem.onsets, settings.strike_zone_s)
            perf = play_targets(setup, score, targets)
            hit = _note_hits(score, perf.hits, settings.timing_window_s)[0]
            out[pad].append({"style": setup.style_names[pad][i], "delay_ms": None if hit is None else hit.time_s * 1e3,
                             "velocity": None if hit is None else int(hit.velocity),
                             "speed": None if hit is None else float(hit.speed)})  # fmt: skip
    return out


def choose_styles(score: Score, setup: DrumSetup, calibration: Mapping[str, Sequence[Mapping[str, Any]]] | None,
                  scale_up_to: float | None = None):
    """Per note, the index of the ProMP whose calibrated hit velocity is nearest the note's velocity.

    ``scale_up_to`` (for ``follow_velocity``, whose gains then scale each stroke to its note): the loudest ProMP
    whose calibrated velocity does not exceed the note's if at most this gain on its impact speed reaches the
    note's, else the nearest. Scaling up is preferred because a stroke scaled *down* lifts less on its way
    between the pads and can brush the other one (measured: an extra tom hit); but not too far up, because the
    rate bound caps a big gain in fast passages (measured: alternating triplets at MIDI 88 came out at ~40 from a
    medium stroke scaled 1.9x, at ~57 from the loud one).
    Without calibration, the pad's ProMPs are assumed ordered soft to loud and split the velocity range evenly.
    """
    styles = []
    speed_range = tuple(setup.env.config.speed_range)
    for nt in score.notes:
        n_styles = len(setup.skills.promps[nt.pad])
        cal = calibration.get(nt.pad) if calibration else None
        if cal and any(c["velocity"] is not None for c in cal):
            cands = [(abs(c["velocity"] - nt.velocity), i) for i, c in enumerate(cal) if c["velocity"] is not None]
            choice = min(cands)[1]
            if scale_up_to is not None:
                wanted = velocity_to_speed(nt.velocity, speed_range)
                below = [(-c["speed"], i) for i, c in enumerate(cal) if c.get("speed") and c["speed"] <= wanted
                         and wanted <= scale_up_to * c["speed"]]  # fmt: skip
                choice = min(below)[1] if below else choice
            styles.append(choice)
        else:
            styles.append(min(n_styles - 1, int((nt.velocity - 1) * n_styles / 127)))
    return styles


# ------------------------------------------------------------------------------------------------ the whole loop


@dataclass
class TrajOptResult:
    """Output of :func:`optimise_score`."""

    score: Score
    plan: np.ndarray  # (n + 1, dof) optimised joint trajectory (step 0 = ready posture)
    targets: np.ndarray  # (n, dof) joint targets played
    shifts: np.ndarray  # (notes,) window shift per note [s]
    styles: list[int]  # ProMP chosen to initialise each note
    performance: Performance
    evaluation: dict[str, Any]  # evaluate_performance of the kept round
    rounds: list[dict[str, Any]] = field(default_factory=list)  # per timing round: figures
    calibration: dict[str, Any] | None = None
    history: list[dict[str, float]] = field(default_factory=list)  # every optimiser step, all rounds
    gains: list[float] | None = None  # per note: the stroke gain of the kept round (follow_velocity), else None
    elapsed_s: float = 0.0


def optimise_score(
    setup: DrumSetup,
    score: Score,
    settings: TrajOptSettings,
    *,
    logger: Any = None,
    progress: Callable[[str], None] | None = None,
    calibration: dict[str, Any] | None = None,
) -> TrajOptResult:
    """Optimise, play and re-time a trajectory for ``score`` (see the module docstring); logs to ``logger``
    (``train/loss``, ``train/promp``, ``train/vaj`` per optimiser step; ``train/timing/*`` per round)."""
    t_start = time.perf_counter()
    say = progress or (lambda msg: None)
    if calibration is None and settings.calibrate:
        calibration = calibrate_strokes(setup, settings)
        say("stroke calibration: " + ", ".join(f"{pad}/{c['style']}: delay {c['delay_ms'] if c['delay_ms'] is None else round(c['delay_ms'], 1)} ms, velocity {c['velocity']}" for pad, lst in calibration.items() for c in lst))  # noqa: E501
    styles = choose_styles(score, setup, calibration, STYLE_SCALE_UP if settings.follow_velocity else None)
    shifts = np.zeros(len(score.notes))
    if calibration:
        for i, (nt, s) in enumerate(zip(score.notes, styles, strict=False)):
            delay = calibration[nt.pad][s]["delay_ms"]
            shifts[i] = -delay / 1e3 if delay is not None else 0.0

    history: list[dict[str, float]] = []
    step_counter = [0]

    def on_iteration(_: int, rec: dict[str, float]) -> None:
        history.append(rec)
        k = step_counter[0]
        step_counter[0] += 1
        if logger is not None and k % int(settings.log_every) == 0:
            logger.scalars({f"train/{name}": value for name, value in rec.items()}, k)

    problem = PlanProblem(setup, score, shifts, settings)
    x, _ = optimise_plan(problem, initial_plan(problem, styles, settings.init), settings.iterations, settings,
                         on_iteration)  # fmt: skip
    optimised = problem.full(torch.as_tensor(x)).numpy()
    deltas = np.zeros(len(score.notes))
    follow = bool(settings.follow_velocity)
    speed_range = tuple(setup.env.config.speed_range)
    wanted = np.array([velocity_to_speed(nt.velocity, speed_range) for nt in score.notes])  # impact speeds [m/s]
    g_lo, g_hi = (float(v) for v in settings.velocity_gain_range)
    gains = np.ones(len(score.notes))
    if follow and calibration:
        for i, (nt, s) in enumerate(zip(score.notes, styles, strict=True)):
            natural = calibration[nt.pad][s].get("speed")
            if natural:  # the style's own impact speed: scale it to the note's
                gains[i] = np.clip(wanted[i] / natural, g_lo, g_hi)
    best_gain, best_off = gains.copy(), np.full(len(score.notes), np.inf)  # per note: its best gain so far
    rounds: list[dict[str, Any]] = []
    best: tuple[Any, ...] | None = None

    def build(g: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """This round's plan (strokes scaled by ``g`` unless None, re-timed) and its servo targets."""
        scaled = optimised if g is None else scale_strokes(optimised, setup, problem.onsets, g)
        plan = retime_plan(scaled, setup, score, deltas)
        return plan, servo_targets(setup, plan, settings.feedforward, planned, settings.strike_zone_s)

    for r in range(int(settings.timing_iterations) + 1):
        planned = np.array([nt.time_s for nt in score.notes]) + shifts - deltas
        if follow:  # no louder stroke than the rate bound lets the arm play (see _rate_limited_gains)
            gains = _rate_limited_gains(setup, planned, gains, build(None)[1], lambda g: build(g)[1])
        plan, targets = build(gains if follow else None)
        perf = play_targets(setup, score, targets)
        ev = evaluate_performance(score, perf.hits, window_s=DEFAULT_WINDOW_S, pads=setup.pads)
        found = _note_hits(score, perf.hits, settings.timing_window_s)
        errors = [None if h is None else h.time_s - nt.time_s for nt, h in zip(score.notes, found, strict=True)]
        timed = [e for e in errors if e is not None]
        vel_off = [abs(h.velocity - nt.velocity) for nt, h in zip(score.notes, found, strict=True) if h is not None]
        info = {"round": r, "f1": ev["f1"], "tp": ev["tp"], "timing_mean_abs_ms": ev["timing_mean_abs_ms"],
                "timing_max_abs_ms": ev["timing_max_abs_ms"], "missed": ev["missed"], "extra": ev["extra"],
                "wrong_pad": ev["wrong_pad"], "velocity_error": ev["velocity_error"],
                "retime_ms": [round(float(v) * 1e3, 3) for v in deltas]}  # fmt: skip
        if follow:
            info["gains"] = [round(float(g), 4) for g in gains]
        rounds.append(info)
        mean_abs = ev["timing_mean_abs_ms"]
        shown = "n/a" if mean_abs is None else f"{mean_abs:.2f} ms"
        vel = ev["velocity_error"]
        say(f"timing round {r}: F1 {ev['f1']:.3f}, mean |error| {shown}, velocity error "
            f"{'n/a' if vel is None else f'{vel:.1f}'}")
        if logger is not None:
            logger.scalar("train/timing/f1", ev["f1"], r)
            if mean_abs is not None:
                logger.scalar("train/timing/mean_abs_ms", mean_abs, r)
                logger.scalar("train/timing/max_abs_ms", ev["timing_max_abs_ms"], r)
            if vel is not None:
                logger.scalar("train/timing/velocity_error", vel, r)
        cost = math.inf if mean_abs is None else mean_abs + (VELOCITY_MS * vel if follow and vel is not None else 0.0)
        key = (ev["tp"] - ev["extra"] - ev["wrong_pad"], -cost)
        if best is None or key > best[0]:
            best = (key, plan, targets, shifts - deltas, perf, ev, gains.copy())
        done = len(timed) == len(errors) and max(abs(e) for e in timed) * 1e3 <= settings.timing_tol_ms
        if follow:
            done = done and max(vel_off) <= settings.velocity_tol
        if done or r == int(settings.timing_iterations):
            break
        for i, (e, h) in enumerate(zip(errors, found, strict=True)):
            if e is not None:
                deltas[i] += e  # late by e -> play this note's part of the plan e earlier
            if not follow:
                continue
            if h is None:  # this gain lost the note: back to the best gain it had (1 if it never hit)
                gains[i] = best_gain[i] if np.isfinite(best_off[i]) else 1.0
                continue
            off = abs(h.velocity - score.notes[i].velocity)
            if off < best_off[i]:
                best_gain[i], best_off[i] = gains[i], off
            if h.speed > 0:
                # Impact speed is about proportional to the gain (until it saturates): one multiplicative step,
                # at most a factor 2 per round so that a saturated stroke does not throw the gain to the limit.
                gains[i] = np.clip(gains[i] * np.clip(wanted[i] / h.speed, 0.5, 2.0), g_lo, g_hi)
    assert best is not None
    _, plan, targets, kept_shifts, perf, ev, kept_gains = best
    return TrajOptResult(score=score, plan=plan, targets=targets, shifts=kept_shifts, styles=list(styles),
                         performance=perf, evaluation=ev, rounds=rounds, calibration=calibration, history=history,
                         gains=[float(g) for g in kept_gains] if follow else None,
                         elapsed_s=time.perf_counter() - t_start)  # fmt: skip


def rate_bounded(setup: DrumSetup, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the env plays of ``targets`` (n, dof) from the ready posture: ``(played, clipped)``, the targets after
    its rate bound (at most ``env.max_delta`` per step, within the joint limits) and, per step, whether the bound
    cut the move there."""
    prev, bound = setup.ready.copy(), setup.env.max_delta
    played = np.empty_like(np.asarray(targets, dtype=np.float64))
    clipped = np.zeros(len(targets), dtype=bool)
    for k, goal in enumerate(targets):
        step = goal - prev
        clipped[k] = bool(np.any(np.abs(step) > bound + 1e-9))
        prev = np.clip(prev + np.clip(step, -bound, bound), setup.q_lo, setup.q_hi)
        played[k] = prev
    return played, clipped


def _rate_limited_gains(setup: DrumSetup, planned: np.ndarray, gains: np.ndarray, unscaled: np.ndarray,
                        targets_of: Callable[[np.ndarray], np.ndarray], tries: int = 8) -> np.ndarray:
    """``gains`` with every louder-than-planned stroke (gain > 1) toned down until it does not make the servos'
    targets outrun the rate bound (``env.max_delta`` per step) more often than the unscaled plan does between the
    previous onset and its own. A clipped target leaves the stick late and slow: the stroke then misses its
    onset (measured: the accents score lost 6 of 24 notes) instead of playing loud."""
    gains = np.asarray(gains, dtype=np.float64).copy()
    steps = np.rint((np.asarray(planned) + setup.count_in_s) / setup.dt).astype(np.int64)
    starts = np.concatenate([[0], steps[:-1]])
    base = np.cumsum(np.concatenate([[0], rate_bounded(setup, unscaled)[1]]))
    targets = targets_of(gains)
    for _ in range(tries):
        now = np.cumsum(np.concatenate([[0], rate_bounded(setup, targets)[1]]))
        n = len(now) - 1
        lo, hi = np.clip(starts, 0, n), np.clip(steps + 1, 0, n)
        over = (gains > 1.0) & ((now[hi] - now[lo]) > (base[hi] - base[lo]))
        if not over.any():
            break
        gains[over] = 1.0 + 0.7 * (gains[over] - 1.0)
        targets = targets_of(gains)
    return gains


def scale_strokes(plan: np.ndarray, setup: DrumSetup, onsets: Sequence[float], gains: Sequence[float]) -> np.ndarray:
    """The full plan with note ``n``'s stroke scaled by ``gains[n]`` (louder above 1, softer below).

    ``b(t)`` is a monotone cubic (PCHIP) through the plan's postures at the planned ``onsets`` (score time; the
    contact postures) and its first and last posture; the excursion ``x - b`` (the lift and downstroke) is scaled
    by ``g(t)``, which holds ``gains[n]`` over note ``n``'s downstroke (the ProMP window before its onset, at most
    half the gap to the previous note) and moves monotonically between notes through at least 1 half-way (no
    stroke is shrunk while the arm travels between pads; 1 before the first note and after the last). The
    postures at the onsets are unchanged, so the stick still meets the pad where and when planned, at a speed
    about ``gains[n]`` times the plan's. Clipped to the joint limits.
    """
    from scipy.interpolate import PchipInterpolator

    plan = np.asarray(plan, dtype=np.float64)
    gains = np.asarray(gains, dtype=np.float64)
    if gains.size == 0 or np.all(gains == 1.0):
        return plan.copy()
    n = plan.shape[0]
    t = np.arange(n) * setup.dt - setup.count_in_s
    k = np.clip(np.rint((np.asarray(onsets, dtype=np.float64) + setup.count_in_s) / setup.dt).astype(np.int64),
                1, n - 2)  # fmt: skip
    k = np.maximum.accumulate(k)
    keep = np.concatenate([[True], np.diff(k) > 0])  # two notes on one step (cannot happen above min_gap_s)
    base = PchipInterpolator(np.concatenate([[t[0]], t[k[keep]], [t[-1]]]),
                             np.concatenate([plan[:1], plan[k[keep]], plan[-1:]]), axis=0)(t)  # fmt: skip
    knots, values, prev, prev_gain = [t[0]], [1.0], t[0], 1.0
    for kn, g in zip(k[keep], gains[keep], strict=True):
        hold = min(float(setup.skills.pre_s), 0.5 * (t[kn] - prev))
        # Half-way through the move from the previous note, no softer than planned: b runs from one pad's
        # contact posture to the next one's, and a shrunk excursion there skims the pad in between (measured:
        # an extra tom hit on the way from a soft snare stroke to a soft tom stroke).
        knots += [0.5 * (prev + t[kn] - hold), t[kn] - hold, t[kn]]
        values += [max(1.0, prev_gain, g), g, g]
        prev, prev_gain = t[kn], g
    knots.append(t[-1] + setup.dt)
    values.append(1.0)
    knots_a, values_a = np.asarray(knots), np.asarray(values)
    ok = np.concatenate([[True], np.diff(knots_a) > 0])  # drop a zero-length hold (a note right after the start)
    gain = PchipInterpolator(knots_a[ok], values_a[ok])(t)
    out = base + gain[:, None] * (plan - base)
    out[0] = plan[0]
    return np.clip(out, setup.q_lo, setup.q_hi)


def retime_plan(plan: np.ndarray, setup: DrumSetup, score: Score, deltas: np.ndarray) -> np.ndarray:
    """The full plan played ``deltas[n]`` seconds earlier around note ``n`` (a smooth time warp).

    ``x'(t) = x(t + delta(t))`` with ``delta`` interpolated between the notes' onsets by a monotone cubic
    (PCHIP; constant before the first and after the last note), and ``x`` resampled by PCHIP too, so no
    stroke overshoots; ``x'(0)`` stays the ready posture.
    """
    from scipy.interpolate import PchipInterpolator

    deltas = np.asarray(deltas, dtype=np.float64)
    if not np.any(deltas):
        return np.array(plan, dtype=np.float64, copy=True)
    n = plan.shape[0]
    t = np.arange(n) * setup.dt
    knots = np.array([nt.time_s for nt in score.notes]) + setup.count_in_s
    if len(knots) == 1:
        delta = np.full(n, deltas[0])
    else:
        delta = PchipInterpolator(knots, deltas, extrapolate=False)(t)
        delta = np.where(t < knots[0], deltas[0], np.where(t > knots[-1], deltas[-1], delta))
    tau = np.clip(t + delta, 0.0, t[-1])
    out = PchipInterpolator(t, plan, axis=0)(tau)
    out[0] = plan[0]
    return out


# ------------------------------------------------------------------------------------------------ files


def kit_dict(setup: DrumSetup) -> dict[str, Any]:
    return json.loads(json.dumps(asdict(setup.kit)))


def save_trajectory(path: str | os.PathLike[str], setup: DrumSetup, result: TrajOptResult,
                    settings: TrajOptSettings) -> None:
    """Write ``trajectory.npz`` (see the module docstring)."""
    meta = {
        "format": FORMAT,
        "score": result.score.to_dict(),
        "kit": kit_dict(setup),
        "dt": setup.dt,
        "count_in_s": setup.count_in_s,
        "tail_s": setup.tail_s,
        "styles": [setup.style_names[nt.pad][s] for nt, s in zip(result.score.notes, result.styles, strict=False)],
        "settings": asdict(settings),
        "skills": None if setup.skills_path is None else str(setup.skills_path),
        "feedforward": settings.feedforward,
        "stroke_gains": result.gains,
    }
    tmp = Path(f"{path}.tmp.npz")
    np.savez_compressed(tmp, targets=result.targets, plan=result.plan, shifts=result.shifts,
                        meta=np.array(json.dumps(meta)))  # fmt: skip
    os.replace(tmp, path)


@dataclass
class StoredTrajectory:
    """A trajectory read back by :func:`load_trajectory`."""

    path: Path
    targets: np.ndarray
    plan: np.ndarray
    shifts: np.ndarray
    meta: dict[str, Any]

    @property
    def score(self) -> Score:
        return Score.from_dict(self.meta["score"])


def load_trajectory(path: str | os.PathLike[str]) -> StoredTrajectory:
    """Read and check a ``trajectory.npz``; :class:`TrajectoryError` naming the file and the fix otherwise."""
    path = Path(path)
    fix = f"recreate it with `{TRAIN_HINT}`"
    if not path.is_file():
        raise TrajectoryError(f"trajectory file {path} does not exist; {fix}")
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except Exception as exc:  # BadZipFile, ValueError, OSError, EOFError: all mean a corrupt file
        raise TrajectoryError(f"{path} is not a readable trajectory file ({type(exc).__name__}: {exc}); {fix}") from exc
    for key in ("targets", "plan", "shifts", "meta"):
        if key not in data:
            raise TrajectoryError(f"{path} has no array {key!r}, so it is not a trajectory file; {fix}")
    try:
        meta = json.loads(str(data["meta"][()]))
    except (ValueError, TypeError) as exc:
        raise TrajectoryError(f"{path}: array 'meta' is not valid JSON ({exc}); {fix}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise TrajectoryError(f"{path}: not a {FORMAT} file; {fix}")
    targets = np.asarray(data["targets"], dtype=np.float64)
    plan = np.asarray(data["plan"], dtype=np.float64)
    if targets.ndim != 2 or plan.shape != (targets.shape[0] + 1, targets.shape[1]):
        raise TrajectoryError(f"{path}: targets {targets.shape} and plan {plan.shape} do not fit together; {fix}")
    if not (np.all(np.isfinite(targets)) and np.all(np.isfinite(plan))):
        raise TrajectoryError(f"{path}: targets or plan contain NaN/inf; {fix}")
    try:
        Score.from_dict(meta["score"])
    except Exception as exc:
        raise TrajectoryError(f"{path}: the stored score cannot be read ({exc}); {fix}") from exc
    return StoredTrajectory(path, targets, plan, np.asarray(data["shifts"], dtype=np.float64), meta)
