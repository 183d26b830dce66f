"""Servo targets of a planned joint trajectory: inverse dynamics (or gravity compensation) so that the PD servo
follows the plan.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from blend_rl.drum.trajopt.setup import DrumSetup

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
    in_zone = (
        (np.abs(t_mid[:, None] - on[None, :]) <= zone_s).any(1)
        if on.size and zone_s > 0
        else np.zeros(mid.shape[0], bool)
    )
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
