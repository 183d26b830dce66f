"""One scripted stroke of the drumming teacher (:mod:`blend_rl.drum.teacher`): its style, the teacher's settings,
the joint-space reference (:class:`StrokePlan`, three quintic segments) and what simulating it gives
(:class:`StrokeResult`).

One stroke
----------
Via-points are solved with :func:`~blend_rl.envs.drumkit.kinematics.tip_ik` (tip-centre targets over the
pad's striking-surface centre ``c``; ``R`` is the tip radius, so a tip centre at ``c_z + R`` touches)::

    q_rest  tip  rest_height above the surface   (start and end of the window)
    q_lift  tip  style.lift above the surface    (top of the upswing)
    q_dip   tip  dip below the contact height    (bottom of the commanded downstroke)

The joint-space reference is three quintic (minimum-jerk-like) segments: rest -> lift (zero velocity at
both ends), lift -> dip (ending with the joint velocity of a downward tip speed ``style.impact_speed``:
a stroke that is still accelerating when it meets the pad, not one that brakes onto it) and dip -> rest
(starting with ``-rebound_coef`` times that velocity: the commanded stick "bounces" back like a drummer's
rebound). The reference turns at only ``dip`` (3 mm) below the contact height, so the commanded tip is
under the surface for a few ms only and the stick hits once instead of chattering on the pad.

The reference is tracked by the model's position servos, the set-point updated every 1 ms physics step,
with gravity and velocity feed-forward through it (``ctrl = q_ref + kv/kp qdot_ref + qfrc_bias/kp``, the
way a position-controlled arm is given a feed-forward term). Without feed-forward the arm sags under
gravity and lags by ~kv/kp (40-70 ms per joint), which bends the tip path so much that soft strokes miss
the pad. The simulated joint positions and velocities are what is recorded, never the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from blend_rl.envs.drumkit import wam
from blend_rl.envs.drumkit.kinematics import tip_position

__all__ = ["DEFAULT_STYLES", "StrokePlan", "StrokeResult", "StrokeStyle", "TeacherConfig"]


# ------------------------------------------------------------------------------------------------------------
# Configuration
# ------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StrokeStyle:
    """One stroke style.

    Attributes:
        name: style name (``soft``, ``medium``, ``loud``).
        lift: height of the tip's lowest point above the pad surface at the top of the upswing [m].
        down_s: duration of the commanded downstroke, top of the upswing to the bottom [s].
        impact_speed: commanded downward tip speed at the bottom of the downstroke [m/s] (the measured
            impact speed differs: the servos lag and may saturate).
    """

    name: str
    lift: float
    down_s: float
    impact_speed: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise ValueError(f"style name must be a non-empty string without '/', got {self.name!r}")
        for attr in ("lift", "down_s", "impact_speed"):
            value = float(getattr(self, attr))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"style {self.name!r}: {attr} must be > 0, got {value!r}")
            object.__setattr__(self, attr, value)


#: Soft strokes: low lift, slow; loud strokes: high lift, fast.
DEFAULT_STYLES: tuple[StrokeStyle, ...] = (
    StrokeStyle("soft", lift=0.06, down_s=0.17, impact_speed=0.5),
    StrokeStyle("medium", lift=0.10, down_s=0.14, impact_speed=1.1),
    StrokeStyle("loud", lift=0.15, down_s=0.12, impact_speed=2.0),
)


@dataclass(frozen=True)
class TeacherConfig:
    """Settings of the scripted teacher (times in s, lengths in m, angles in rad).

    Attributes:
        pre_s, post_s: recorded window ``[onset - pre_s, onset + post_s]``.
        control_dt: recording period (control rate); ``pre_s`` and ``post_s`` must be multiples of it.
        upswing_s: the upswing starts this long before the bottom of the downstroke.
        rest_height: tip height above the surface at rest (window start and end).
        dip: how far below the contact height the reference turns around.
        rebound_s: duration of the rebound segment back to rest.
        rebound_coef: commanded rebound speed as a fraction of the commanded impact speed.
        settle_s: simulated time at rest before the window starts.
        onset_jitter_s: std of the deliberate onset timing error (clipped at 2 std).
        tempo_jitter: relative std of the upswing and downstroke durations.
        lift_noise: lift height is scaled by a uniform factor in ``[1 - lift_noise, 1 + lift_noise]``.
        posture_std: std of the offsets of the non-IK joints (and half of it for the IK seed).
        strike_xy_std: std of the strike point's horizontal offset from the pad centre.
        calib_iters: timing-calibration iterations per pad/style and per demonstration.
        calib_tol_s: stop iterating when the contact is this close to the intended onset.
        max_contact_error_s: reject a stroke whose contact misses the intended onset by more.
        max_redraws: give up (raise) after this many rejected strokes for one pad and style.
    """

    pre_s: float = 0.35
    post_s: float = 0.15
    control_dt: float = 0.01
    upswing_s: float = 0.32
    rest_height: float = 0.03
    dip: float = 0.003
    rebound_s: float = 0.12
    rebound_coef: float = 0.5
    settle_s: float = 0.1
    onset_jitter_s: float = 0.0015
    tempo_jitter: float = 0.03
    lift_noise: float = 0.10
    posture_std: float = 0.03
    strike_xy_std: float = 0.004
    calib_iters: int = 4
    calib_tol_s: float = 2.5e-4
    max_contact_error_s: float = 1e-3
    max_redraws: int = 20

    def __post_init__(self) -> None:
        for attr in ("pre_s", "post_s", "control_dt", "upswing_s", "rebound_s", "calib_tol_s"):
            value = float(getattr(self, attr))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TeacherConfig.{attr} must be > 0, got {value!r}")
        for attr in ("rest_height", "dip", "rebound_coef", "settle_s", "onset_jitter_s", "tempo_jitter",
                     "lift_noise", "posture_std", "strike_xy_std", "max_contact_error_s"):  # fmt: skip
            value = float(getattr(self, attr))
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"TeacherConfig.{attr} must be >= 0, got {value!r}")
        for attr in ("pre_s", "post_s"):
            steps = float(getattr(self, attr)) / self.control_dt
            if abs(steps - round(steps)) > 1e-6:
                raise ValueError(
                    f"TeacherConfig.{attr}={getattr(self, attr)!r} must be a multiple of control_dt={self.control_dt!r}"
                )
        if self.control_dt < wam.TIMESTEP:
            raise ValueError(f"control_dt must be >= the physics step {wam.TIMESTEP} s, got {self.control_dt!r}")
        if self.lift_noise >= 1:
            raise ValueError(f"lift_noise must be < 1 (a relative +- range), got {self.lift_noise!r}")

    @property
    def times(self) -> np.ndarray:
        """Recording times relative to the onset: ``-pre_s, -pre_s + dt, ..., post_s``."""
        n = int(round((self.pre_s + self.post_s) / self.control_dt)) + 1
        return np.round(-self.pre_s + self.control_dt * np.arange(n), 12)


# ------------------------------------------------------------------------------------------------------------
# Reference trajectories
# ------------------------------------------------------------------------------------------------------------


def _quintic(p0, v0, p1, v1, duration: float) -> np.ndarray:
    """Coefficients (6, dof) of the quintic with position/velocity p0, v0 at 0 and p1, v1 at ``duration``,
    zero acceleration at both ends."""
    T = float(duration)
    p0, v0, p1, v1 = (np.asarray(x, dtype=float) for x in (p0, v0, p1, v1))
    A = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    b = np.stack([p1 - p0 - v0 * T, v1 - v0, np.zeros_like(p0)])
    return np.vstack([p0, v0, np.zeros_like(p0), np.linalg.solve(A, b)])


def _eval_quintic(coef: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(6)
    powers = tau[:, None] ** k
    dpowers = np.where(k > 0, k * tau[:, None] ** np.maximum(k - 1, 0), 0.0)
    return powers @ coef, dpowers @ coef


@dataclass(frozen=True)
class StrokePlan:
    """A planned stroke: joint via-points, segment durations and the noise that produced them."""

    pad: str
    style: str
    q_rest: np.ndarray
    q_lift: np.ndarray
    q_dip: np.ndarray
    qd_dip: np.ndarray  # joint velocity at the bottom (downward tip speed)
    upswing_s: float
    down_s: float
    rebound_s: float
    rebound_coef: float
    jitter_s: float  # deliberate onset offset
    contact_z: float  # tip-centre height at which the tip touches the pad surface

    def reference_contact_time(self, t_bottom: float, dof: int, stick_length: float) -> float:
        """When the *reference* tip first reaches the contact height (0.1 ms resolution, interpolated)."""
        t = np.arange(t_bottom - self.down_s, t_bottom + 1e-9, 1e-4)
        z = tip_position(self.reference(t, t_bottom)[0], dof, stick_length)[:, 2] - self.contact_z
        k = int(np.argmax(z <= 0.0))
        if k == 0:
            return float(t[0]) if z[0] <= 0 else math.nan
        return float(t[k - 1] + (t[k] - t[k - 1]) * z[k - 1] / (z[k - 1] - z[k]))

    def reference(self, t: np.ndarray, t_bottom: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint reference (positions, velocities) at times ``t`` for a bottom at ``t_bottom``."""
        t = np.asarray(t, dtype=float)
        zero = np.zeros_like(self.q_rest)
        t_peak = t_bottom - self.down_s
        t_up = t_peak - self.upswing_s
        q = np.broadcast_to(self.q_rest, t.shape + self.q_rest.shape).copy()
        qd = np.zeros_like(q)
        segments = (
            (t_up, self.upswing_s, _quintic(self.q_rest, zero, self.q_lift, zero, self.upswing_s)),
            (t_peak, self.down_s, _quintic(self.q_lift, zero, self.q_dip, self.qd_dip, self.down_s)),
            (t_bottom, self.rebound_s,
             _quintic(self.q_dip, -self.rebound_coef * self.qd_dip, self.q_rest, zero, self.rebound_s)),
        )  # fmt: skip
        for start, duration, coef in segments:
            sel = (t >= start) & (t < start + duration)
            if sel.any():
                q[sel], qd[sel] = _eval_quintic(coef, t[sel] - start)
        return q, qd


@dataclass
class StrokeResult:
    """Outcome of one simulated stroke (times relative to the score onset)."""

    ok: bool
    reason: str
    contact_time: float = math.nan
    impact_speed: float = math.nan
    n_contacts: int = 0  # separate touch episodes on the intended pad
    t: np.ndarray | None = None  # (n,) physics-step times
    qpos: np.ndarray | None = None  # (n, dof) at those times
    qvel: np.ndarray | None = None
