"""Scripted drumming teacher: simulated single-stroke demonstrations for fitting the stroke ProMPs.

The thesis (Chapter 6) fits 3 ProMPs per drum pad from a few human demonstrations each. Here a scripted
teacher plays those demonstrations on the simulated Barrett WAM of :mod:`blend_rl.envs.drumkit.wam`:
single strokes on every pad in three styles (soft, medium, loud), with human-like noise.

The stroke itself (via-points, the quintic reference, the servo feed-forward) is described in
:mod:`blend_rl.drum.strokes`, with its style, the teacher's settings and the plan / result types.

Timing calibration
------------------
The servos still lag the reference (the simulated contact comes 1 ms (soft) to 4.5 ms (loud) after the
reference tip reaches the pad; ``settings["servo_lag_s"]``), so the tip does not touch the pad when the
reference does. The whole
reference is timed by its bottom time ``t_b = onset + delta``. ``delta`` is calibrated first per pad and
style on the noise-free stroke, then refined per demonstration (its noise changes the lag a little): each
iteration simulates the stroke, measures the first tip-pad contact time (from ``data.contact``, refined to
sub-millisecond precision by interpolating the tip-pad signed distance between the last free and the first
touching step) and shifts ``delta`` by the error. The system is time-invariant up to the 1 ms step, so this
converges in 1-3 iterations to within ``calib_tol_s`` (0.25 ms).

Recording
---------
Joint positions and velocities are recorded at every physics step and resampled (linear interpolation
between 1 ms samples) at the control rate (100 Hz) on the window ``[t_c - pre_s, t_c + post_s]`` around the
*simulated* contact time ``t_c``: a demonstration's onset (time 0 of :attr:`Demonstrations.times`) is the
moment its stick actually touched the pad. ``contact_errors`` keeps ``t_c`` minus the score onset (the
teacher's timing error, including the deliberate jitter stored as ``timing_jitter``); ``impact_speeds``
is the tip speed (norm of the stick-tip site velocity) in the first touching step, before contact forces
act. The stick rebounds off the pad, so joint velocities (mostly J4, J6) jump at the onset sample.

A stroke is rejected and re-drawn when the tip does not hit the intended pad, touches anything else, hits
more than once, or misses the calibrated onset by more than ``max_contact_error_s``.

Noise (seeded :class:`numpy.random.Generator`, one independent stream per pad and style)
----------------------------------------------------------------------------------------------
* onset timing jitter (normal, ``onset_jitter_s`` std, clipped at 2 std) and segment-duration jitter
  (``tempo_jitter`` relative std),
* lift height (uniform +-``lift_noise``, i.e. +-10 %),
* posture: offsets of the joints the IK does not move (J3, J5, J7 of the 7-DoF arm; J3 of the 4-DoF
  arm) and of the IK seed of the active joints, which moves the solution along the redundant null space,
* strike point (normal xy offset, ``strike_xy_std``).

The demonstrations it records are a :class:`~blend_rl.drum.stroke_demonstrations.Demonstrations` (file
format, validation, loading: :mod:`blend_rl.drum.stroke_demonstrations`). Regenerate the shipped data with::

    python -m blend_rl.drum.teacher --out data/drum/demos.npz
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from typing import Any

import mujoco
import numpy as np

from blend_rl.drum.stroke_demonstrations import FIELDS_1D, FIELDS_3D, Demonstrations
from blend_rl.drum.strokes import DEFAULT_STYLES, StrokePlan, StrokeResult, StrokeStyle, TeacherConfig
from blend_rl.envs.drumkit import wam
from blend_rl.envs.drumkit.kinematics import tip_ik, tip_position

__all__ = [
    "DEFAULT_STYLES",
    "ScriptedTeacher",
    "StrokePlan",
    "StrokeResult",
    "StrokeStyle",
    "TeacherConfig",
    "generate_demonstrations",
    "main",
]

# ------------------------------------------------------------------------------------------------------------
# The teacher
# ------------------------------------------------------------------------------------------------------------


class ScriptedTeacher:
    """Plans, simulates and calibrates single strokes on one kit (see the module docstring).

    Args:
        kit: the drum kit and arm (default :class:`~blend_rl.envs.drumkit.wam.KitSpec()`, 7-DoF).
        config: teacher settings.
        styles: the stroke styles.
    """

    def __init__(
        self,
        kit: wam.KitSpec | None = None,
        config: TeacherConfig | None = None,
        styles: Sequence[StrokeStyle] = DEFAULT_STYLES,
    ) -> None:
        self.kit = kit if kit is not None else wam.KitSpec()
        self.config = config if config is not None else TeacherConfig()
        self.styles = {s.name: s for s in styles}
        if len(self.styles) != len(styles) or not styles:
            raise ValueError(f"style names must be unique and at least one given, got {[s.name for s in styles]}")
        self.dof = self.kit.dof
        self.model = wam.build_model(self.kit)
        self.data = mujoco.MjData(self.model)
        self.tip_geom = wam.tip_geom_id(self.model)
        self.tip_site = wam.tip_site_id(self.model)
        self.pad_geoms = wam.pad_geom_ids(self.model)
        self.pad_specs = {p.name: p for p in self.kit.pads}
        self.dt = float(self.model.opt.timestep)
        self.kp = self.model.actuator_gainprm[:, 0].copy()
        self.kv = -self.model.actuator_biasprm[:, 2].copy()
        # IK moves J1, J2, J4 (+J6 on the 7-DoF arm), as wam.strike_postures does; the rest carry posture noise.
        self.active = (0, 1, 3, 5) if self.dof == 7 else (0, 1, 3)
        self.passive = tuple(j for j in range(self.dof) if j not in self.active)
        self._seed = {p: wam.strike_postures(self.kit, p)[0] for p in self.pad_specs}
        self._delta: dict[tuple[str, str], float] = {}
        self._lag: dict[tuple[str, str], float] = {}

    # ---- planning ------------------------------------------------------------------------------------------

    def _ik(self, target: np.ndarray, seed: np.ndarray, what: str) -> np.ndarray:
        q = tip_ik(target, seed, self.dof, self.kit.stick_length, active=self.active)
        err = float(np.linalg.norm(tip_position(q, self.dof, self.kit.stick_length) - target))
        if err > 1e-3:
            raise ValueError(
                f"IK for the {what} via-point (tip at {np.round(target, 3).tolist()}) misses by {err * 1e3:.1f} mm: "
                "the pad is out of reach of this arm; move it closer or lower the lift heights"
            )
        return q

    def plan(self, pad: str, style: str, rng: np.random.Generator | None = None) -> StrokePlan:
        """Via-points and timing of one stroke; noise-free if ``rng`` is None."""
        if pad not in self.pad_specs:
            raise ValueError(f"no pad {pad!r} in this kit; pads are {list(self.pad_specs)}")
        if style not in self.styles:
            raise ValueError(f"unknown style {style!r}; styles are {list(self.styles)}")
        cfg, st = self.config, self.styles[style]
        centre = np.array(self.pad_specs[pad].pos, dtype=float)
        seed = self._seed[pad].copy()
        lift, up_s, down_s, jitter, xy = st.lift, cfg.upswing_s - st.down_s, st.down_s, 0.0, np.zeros(2)
        if up_s <= 0.02:
            raise ValueError(
                f"style {style!r}: down_s={st.down_s} leaves no time for the upswing (upswing_s={cfg.upswing_s})"
            )
        if rng is not None:
            jit, tj = cfg.onset_jitter_s, cfg.tempo_jitter
            seed[list(self.passive)] += rng.normal(0.0, cfg.posture_std, len(self.passive))
            seed[list(self.active)] += rng.normal(0.0, 0.5 * cfg.posture_std, len(self.active))
            lift *= rng.uniform(1.0 - cfg.lift_noise, 1.0 + cfg.lift_noise)
            up_s *= 1.0 + np.clip(rng.normal(0.0, tj), -2 * tj, 2 * tj)
            down_s *= 1.0 + np.clip(rng.normal(0.0, tj), -2 * tj, 2 * tj)
            jitter = float(np.clip(rng.normal(0.0, jit), -2 * jit, 2 * jit))
            xy = rng.normal(0.0, cfg.strike_xy_std, 2)
        strike = centre + np.array([xy[0], xy[1], wam.TIP_RADIUS])  # tip centre touching the surface here
        q_rest = self._ik(strike + [0, 0, cfg.rest_height], seed, "rest")
        q_lift = self._ik(strike + [0, 0, lift], q_rest, "lift")
        q_dip = self._ik(strike - [0, 0, cfg.dip], q_rest, "dip")
        # Joint velocity of a downward tip velocity at q_dip (damped pseudo-inverse on the active joints).
        L = self.kit.stick_length
        p0 = tip_position(q_dip, self.dof, L)
        J = np.zeros((3, len(self.active)))
        for c, j in enumerate(self.active):
            dq = np.zeros(self.dof)
            dq[j] = 1e-6
            J[:, c] = (tip_position(q_dip + dq, self.dof, L) - p0) / 1e-6
        qd_dip = np.zeros(self.dof)
        qd_dip[list(self.active)] = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(3), [0.0, 0.0, -st.impact_speed])
        return StrokePlan(pad, style, q_rest, q_lift, q_dip, qd_dip, float(up_s), float(down_s), cfg.rebound_s,
                          cfg.rebound_coef, jitter, float(strike[2]))  # fmt: skip

    # ---- simulation ----------------------------------------------------------------------------------------

    def simulate(self, plan: StrokePlan, t_bottom: float, target_onset: float = 0.0) -> StrokeResult:
        """Simulate ``plan`` with its downstroke bottom at ``t_bottom`` (s, score time, onset at 0).

        The arm starts at rest at ``plan.q_rest``; the run covers the window around ``target_onset`` with
        margins. Returns the contact time / impact speed and the joint states at every physics step.
        """
        cfg, m, d, dt = self.config, self.model, self.data, self.dt
        t0 = target_onset - cfg.pre_s - cfg.settle_s
        t_end = max(t_bottom + cfg.rebound_s, target_onset + cfg.post_s) + 0.03
        n = int(math.ceil((t_end - t0) / dt)) + 1
        t = t0 + dt * np.arange(n)
        q_ref, qd_ref = plan.reference(t, t_bottom)
        # Feed-forward through the servo set-point. Without it the arm sags under gravity and lags the
        # reference by ~kv/kp (40-70 ms), which distorts the tip path so much that soft strokes miss the pad.
        ff_v = (self.kv / self.kp) * qd_ref  # velocity feed-forward
        inv_kp = 1.0 / self.kp  # gravity / bias-force feed-forward

        mujoco.mj_resetData(m, d)
        d.qpos[:] = plan.q_rest
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        qpos = np.empty((n, self.dof))
        qvel = np.empty((n, self.dof))
        pad_geom, tip = self.pad_geoms[plan.pad], self.tip_geom
        jacp = np.zeros((3, m.nv))
        prev_gap = math.inf
        first_k, first_gap, last_contact_k = -1, 0.0, -10
        episodes, impact_speed, contact_time = 0, math.nan, math.nan
        for k in range(n):
            qpos[k] = d.qpos
            qvel[k] = d.qvel
            d.ctrl[:] = q_ref[k] + ff_v[k] + d.qfrc_bias * inv_kp
            mujoco.mj_step(m, d)  # contacts and kinematics in `d` now describe the state at t[k]
            touching = False
            for i in range(d.ncon):
                con = d.contact[i]
                if con.geom1 != tip and con.geom2 != tip:
                    continue
                other = con.geom2 if con.geom1 == tip else con.geom1
                if other != pad_geom:
                    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, other)
                    return StrokeResult(False, f"tip touched {name!r} at t={t[k] * 1e3:.1f} ms")
                touching = True
            if touching:
                if first_k < 0:
                    first_k = k
                    first_gap = mujoco.mj_geomDistance(m, d, tip, pad_geom, 1.0, None)
                    mujoco.mj_jacSite(m, d, jacp, None, self.tip_site)
                    impact_speed = float(np.linalg.norm(jacp @ qvel[k]))
                    # Sub-step contact time: the signed distance is ~linear in time over one 1 ms step.
                    gap0 = prev_gap if math.isfinite(prev_gap) else 0.0
                    frac = gap0 / (gap0 - first_gap) if gap0 - first_gap > 0 else 1.0
                    contact_time = float(t[k - 1] + dt * frac) if k > 0 else float(t[k])
                if k - last_contact_k > 1:
                    episodes += 1
                last_contact_k = k
            else:
                prev_gap = mujoco.mj_geomDistance(m, d, tip, pad_geom, 1.0, None)
        if first_k < 0:
            return StrokeResult(False, "the tip never touched the pad", t=t, qpos=qpos, qvel=qvel)
        return StrokeResult(True, "", contact_time, impact_speed, episodes, t, qpos, qvel)

    def calibrate(self, pad: str, style: str) -> float:
        """Bottom-time offset ``delta`` (s) so that the noise-free stroke touches the pad at its onset."""
        key = (pad, style)
        if key not in self._delta:
            plan = self.plan(pad, style)
            delta = 0.0
            for _ in range(max(self.config.calib_iters, 1) + 2):
                res = self.simulate(plan, delta)
                if not res.ok:
                    raise RuntimeError(f"noise-free {style} stroke on {pad!r} fails: {res.reason}")
                err = res.contact_time
                if abs(err) < self.config.calib_tol_s:
                    break
                delta -= err
            self._delta[key] = delta
            # Servo lag: simulated contact minus the moment the reference tip reaches the pad.
            self._lag[key] = res.contact_time - plan.reference_contact_time(delta, self.dof, self.kit.stick_length)
        return self._delta[key]

    def servo_lag(self, pad: str, style: str) -> float:
        """Simulated minus reference contact time of the calibrated noise-free stroke (s)."""
        self.calibrate(pad, style)
        return self._lag[(pad, style)]

    def demonstrate(self, pad: str, style: str, rng: np.random.Generator) -> tuple[StrokeResult, StrokePlan, int]:
        """One accepted noisy stroke: (result, plan, number of rejected draws before it)."""
        cfg = self.config
        base = self.calibrate(pad, style)
        reasons: list[str] = []
        for attempt in range(cfg.max_redraws + 1):
            plan = self.plan(pad, style, rng)
            target = plan.jitter_s
            delta = base
            res = StrokeResult(False, "not simulated")
            for _ in range(max(cfg.calib_iters, 1)):
                res = self.simulate(plan, target + delta, target)
                if not res.ok:
                    break
                err = res.contact_time - target
                if abs(err) < cfg.calib_tol_s:
                    break
                delta -= err
            if res.ok:
                err = res.contact_time - target
                if res.n_contacts != 1:
                    res = replace(res, ok=False, reason=f"{res.n_contacts} separate hits on the pad")
                elif abs(err) > cfg.max_contact_error_s:
                    res = replace(res, ok=False, reason=f"contact {err * 1e3:.2f} ms off the intended onset")
                elif res.contact_time - cfg.pre_s < res.t[0] or res.contact_time + cfg.post_s > res.t[-1]:
                    res = replace(res, ok=False, reason="window not covered by the simulation")
            if res.ok:
                return res, plan, attempt
            reasons.append(res.reason)
        raise RuntimeError(
            f"{cfg.max_redraws + 1} noisy {style} strokes on {pad!r} were all rejected (last reasons: {reasons[-3:]}); "
            "reduce the noise in TeacherConfig"
        )

    def record(self, res: StrokeResult) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities (T, dof) on the recording grid around the simulated contact."""
        grid = res.contact_time + self.config.times
        pos = np.stack([np.interp(grid, res.t, res.qpos[:, j]) for j in range(self.dof)], axis=-1)
        vel = np.stack([np.interp(grid, res.t, res.qvel[:, j]) for j in range(self.dof)], axis=-1)
        return pos, vel


# ------------------------------------------------------------------------------------------------------------
# Generation
# ------------------------------------------------------------------------------------------------------------


def _kit_settings(kit: wam.KitSpec) -> dict[str, Any]:
    return {
        "dof": kit.dof,
        "stick_length": kit.stick_length,
        "shoulder_height": kit.shoulder_height,
        "contact_solref": list(kit.contact_solref),
        "pads": [{"name": p.name, "pos": list(p.pos), "radius": p.radius, "thickness": p.thickness} for p in kit.pads],
    }


def generate_demonstrations(
    kit: wam.KitSpec | None = None,
    per_style: int = 10,
    seed: int = 0,
    config: TeacherConfig | None = None,
    styles: Sequence[StrokeStyle] = DEFAULT_STYLES,
    pads: Sequence[str] | None = None,
    verbose: bool = False,
) -> Demonstrations:
    """Play ``per_style`` noisy strokes per pad and style with the scripted teacher.

    Each (pad, style) draws its noise from its own stream ``default_rng([seed, pad index, style index])``
    (indices in the kit's pad list and in ``styles``), so the data of one pad/style does not depend on
    which other pads or styles are generated. Deterministic per seed.
    """
    if int(per_style) != per_style or per_style < 2:
        raise ValueError(f"per_style must be an integer >= 2 (a ProMP needs 2+ demonstrations), got {per_style!r}")
    teacher = ScriptedTeacher(kit, config, styles)
    kit, cfg = teacher.kit, teacher.config
    kit_pads = list(kit.pad_names)
    pads = kit_pads if pads is None else list(pads)
    for p in pads:
        if p not in kit_pads:
            raise ValueError(f"no pad {p!r} in this kit; pads are {kit_pads}")
    style_names = [s.name for s in styles]
    fields: dict[str, dict[str, dict[str, np.ndarray]]] = {name: {} for name in FIELDS_3D + FIELDS_1D}
    rejected: dict[str, dict[str, int]] = {}
    delta: dict[str, dict[str, float]] = {}
    lag: dict[str, dict[str, float]] = {}
    start = time.perf_counter()
    for pad in pads:
        for name in fields:
            fields[name][pad] = {}
        rejected[pad], delta[pad], lag[pad] = {}, {}, {}
        for si, style in enumerate(style_names):
            rng = np.random.default_rng([int(seed), kit_pads.index(pad), si])
            delta[pad][style] = teacher.calibrate(pad, style)
            lag[pad][style] = teacher.servo_lag(pad, style)
            rows: dict[str, list] = {name: [] for name in fields}
            n_rej = 0
            for _ in range(int(per_style)):
                res, plan, n_bad = teacher.demonstrate(pad, style, rng)
                n_rej += n_bad
                pos, vel = teacher.record(res)
                rows["positions"].append(pos)
                rows["velocities"].append(vel)
                rows["impact_speeds"].append(res.impact_speed)
                rows["contact_errors"].append(res.contact_time)
                rows["timing_jitter"].append(plan.jitter_s)
            for name in fields:
                # Joint states are rounded to float32 (the precision they are stored with, far below the noise).
                dtype = np.float32 if name in FIELDS_3D else np.float64
                fields[name][pad][style] = np.asarray(rows[name], dtype=dtype).astype(np.float64)
            rejected[pad][style] = n_rej
            if verbose:
                v, e = fields["impact_speeds"][pad][style], fields["contact_errors"][pad][style]
                print(
                    f"  {pad:>10s} {style:<7s} n={per_style} impact {v.mean():.2f}+-{v.std():.2f} m/s, "
                    f"|contact error| max {np.abs(e).max() * 1e3:.2f} ms, servo lag {lag[pad][style] * 1e3:+.1f} ms, "
                    f"rejected {n_rej}  [{time.perf_counter() - start:.1f} s]",
                    flush=True,
                )
    settings = {
        "seed": int(seed),
        "per_style": int(per_style),
        "kit": _kit_settings(kit),
        "styles": [asdict(s) for s in styles],
        "teacher": asdict(cfg),
        "calibrated_bottom_offset_s": delta,
        "servo_lag_s": lag,
        "rejected": rejected,
        "physics_dt": teacher.dt,
        "generation_s": round(time.perf_counter() - start, 3),
    }
    return Demonstrations(**fields, times=cfg.times, pre_s=cfg.pre_s, post_s=cfg.post_s, dof=kit.dof,
                          settings=settings)  # fmt: skip


# ------------------------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m blend_rl.drum.teacher", description="Generate scripted stroke demonstrations (MuJoCo WAM)."
    )
    parser.add_argument("--out", default="data/drum/demos.npz", help="output .npz (+ a .json sidecar next to it)")
    parser.add_argument("--dof", type=int, default=7, choices=(4, 7), help="WAM version")
    parser.add_argument("--kit", default="default", choices=("default", "four"), help="two-pad or four-pad kit")
    parser.add_argument("--per-style", type=int, default=10, help="demonstrations per pad and style (>= 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pre-s", type=float, default=TeacherConfig.pre_s, help="window start before the onset [s]")
    parser.add_argument("--post-s", type=float, default=TeacherConfig.post_s, help="window end after the onset [s]")
    args = parser.parse_args(argv)
    if args.per_style < 2:
        parser.error("--per-style must be >= 2 (a ProMP needs at least 2 demonstrations)")
    pads = wam.DEFAULT_PADS if args.kit == "default" else wam.FOUR_PAD_KIT
    kit = wam.KitSpec(pads=pads, dof=args.dof)
    config = TeacherConfig(pre_s=args.pre_s, post_s=args.post_s)
    print(
        f"scripted teacher: {args.dof}-DoF WAM, pads {list(kit.pad_names)}, {args.per_style} demos per style, "
        f"seed {args.seed}"
    )
    start = time.perf_counter()
    demos = generate_demonstrations(kit, per_style=args.per_style, seed=args.seed, config=config, verbose=True)
    path, sidecar = demos.save(args.out)
    elapsed = time.perf_counter() - start
    size = path.stat().st_size + sidecar.stat().st_size
    print(f"wrote {path} and {sidecar} ({size / 1024:.0f} KiB) in {elapsed:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
