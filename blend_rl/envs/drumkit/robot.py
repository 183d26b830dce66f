"""The Barrett WAM's data (no MuJoCo): the simulation step, link masses, joint armature, servo gains, torque limits,
the ready posture, the drumstick's sizes, and the names of its joints, actuators and links in the model
(:mod:`blend_rl.envs.drumkit.wam` builds the model from them)."""

from __future__ import annotations

import numpy as np

__all__ = [
    "ARMATURE",
    "BASE_MASS",
    "FORCE_LIMITS",
    "KP",
    "KV",
    "LINK_MASSES_4DOF",
    "LINK_MASSES_7DOF",
    "READY_POSTURE_4DOF",
    "READY_POSTURE_7DOF",
    "STICK_MASS",
    "STICK_RADIUS",
    "TIMESTEP",
    "TIP_MASS",
    "TIP_RADIUS",
    "actuator_names",
    "joint_names",
    "link_body_names",
    "link_masses",
    "ready_posture",
]

TIMESTEP = 0.001  # 1 ms: fast enough for stiff position servos and short stick-pad impacts

# --- Inertial data ---------------------------------------------------------------------------------
# Link masses [kg] from libbarrett's WAM configuration (wam7*.conf / wam4.conf "dynamics" section,
# which reproduces Barrett's WAM inertial specification). Link 4 differs between the arms: on the
# 7-DoF arm it carries the wrist's motors (2.400 kg), on the 4-DoF arm it is the elbow plus the
# "blank" outer link (1.065 kg). The base does not move, so its mass only matters for reporting.
BASE_MASS = 9.97059584
LINK_MASSES_7DOF: tuple[float, ...] = (
    10.76768767,  # link 1: shoulder yaw housing (carries the J2-J4 motors)
    3.87493756,  # link 2: shoulder pitch
    1.80228141,  # link 3: upper arm
    2.40016804,  # link 4: elbow + forearm with wrist motors
    0.12376019,  # link 5: wrist yaw
    0.41797364,  # link 6: wrist pitch
    0.06864753,  # link 7: wrist palm / tool plate
)
LINK_MASSES_4DOF: tuple[float, ...] = (10.76768767, 3.87493756, 1.80228141, 1.06513649)

# Reflected motor + cable-drive inertia [kg m^2] added as joint armature. J1, J2, J4: 0.205, 0.094,
# 0.094 are the reflected drive inertias published with Barrett's 4-DoF dynamic model; J3 shares
# J2's drive size; the wrist values are order-of-magnitude estimates (small motors, low ratios).
# Besides realism, armature keeps the light wrist links well conditioned for the stiff servos at 1 ms.
ARMATURE: tuple[float, ...] = (0.205, 0.094, 0.094, 0.094, 0.01, 0.01, 0.002)

# --- Servo gains -------------------------------------------------------------------------------------
# kp [Nm/rad]: libbarrett's default joint-position PID gains for the WAM (900, 2500, 600, 500 for the
# shoulder/elbow; its wrist values 50, 50, 8). They are stiff enough that gravity sag stays < 0.02 rad.
KP: tuple[float, ...] = (900.0, 2500.0, 600.0, 500.0, 50.0, 50.0, 8.0)
# kv [Nm s/rad]: *not* libbarrett's kd (the real arm has large joint friction that the sim lacks, so
# those would ring here). Chosen as ~critical damping, 2 sqrt(kp * M_ii), with M_ii the joint-space
# inertia (armature included) of the 7-DoF arm at READY_POSTURE_7DOF. Elsewhere the damping ratio stays
# within ~0.7 (J1, arm outstretched) to ~1.4 (4-DoF arm, lighter). implicitfast integrates this damping
# implicitly, so it cannot destabilise the 1 ms step.
KV: tuple[float, ...] = (60.0, 120.0, 24.0, 20.0, 1.5, 1.7, 0.25)
# Torque limits [Nm] (actuator forcerange). Barrett quotes peak torques of a few tens of Nm for J1-J4
# and 5-10 Nm for the wrist; libbarrett's own demo PID clamps at 25, 20, 15, 15, 5, 5, 5 Nm, which is
# conservative. J2 needs ~30 Nm to hold the outstretched arm against gravity, hence 60.
FORCE_LIMITS: tuple[float, ...] = (60.0, 60.0, 45.0, 30.0, 10.0, 10.0, 5.0)

#: A relaxed drumming posture (elbow bent, stick pointing down-forward, tip ~0.6 m in front of and
#: ~0.25 m below the shoulder), also stored as the model keyframe ``ready``.
READY_POSTURE_7DOF: tuple[float, ...] = (0.0, 0.6, 0.0, 1.9, 0.0, 0.55, 0.0)
READY_POSTURE_4DOF: tuple[float, ...] = (0.0, 0.5, 0.0, 2.25)

# Drumstick: a 5A hickory stick weighs ~45 g and is ~14 mm thick.
STICK_MASS = 0.045
STICK_RADIUS = 0.007
TIP_RADIUS = 0.012  # larger than a real bead so a 1 ms step never tunnels through a 2 cm pad
TIP_MASS = 0.005


# --- Names and constants -------------------------------------------------------------------------------


def joint_names(dof: int = 7) -> tuple[str, ...]:
    """Hinge names ``wam_j1 .. wam_j<dof>`` in joint order (= qpos order)."""
    _check_dof(dof)
    return tuple(f"wam_j{i}" for i in range(1, dof + 1))


def actuator_names(dof: int = 7) -> tuple[str, ...]:
    """Position-actuator names ``wam_a1 ..`` (ctrl order = joint order)."""
    _check_dof(dof)
    return tuple(f"wam_a{i}" for i in range(1, dof + 1))


def link_body_names(dof: int = 7) -> tuple[str, ...]:
    """Names of the moving link bodies ``wam_link1 ..`` (the stick body ``stick`` is separate)."""
    _check_dof(dof)
    return tuple(f"wam_link{i}" for i in range(1, dof + 1))


def link_masses(dof: int = 7) -> tuple[float, ...]:
    """Configured masses of the moving links [kg] (libbarrett values; see module constants)."""
    _check_dof(dof)
    return LINK_MASSES_7DOF if dof == 7 else LINK_MASSES_4DOF


def ready_posture(dof: int = 7) -> np.ndarray:
    """The ``ready`` keyframe posture (rad)."""
    _check_dof(dof)
    return np.array(READY_POSTURE_7DOF if dof == 7 else READY_POSTURE_4DOF)


def _check_dof(dof: int) -> None:
    if dof not in (4, 7):
        raise ValueError(f"dof must be 4 or 7 (the two Barrett WAM versions), got {dof!r}")
