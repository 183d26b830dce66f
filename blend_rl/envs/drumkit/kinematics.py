"""Plain-numpy forward kinematics of the Barrett WAM (standard DH, no MuJoCo needed).

Convention
----------
Standard ("distal") Denavit-Hartenberg as used in the Barrett WAM manual::

    T_i(theta_i) = Rz(theta_i) @ Tz(d_i) @ Tx(a_i) @ Rx(alpha_i)
    frame_i = frame_{i-1} @ T_i(theta_i),        frame_0 = arm base frame

so joint ``i`` rotates about the z axis of DH frame ``i - 1``. Frame 0 sits at the shoulder (where the
J1 and J2 axes intersect) with z up; it is also the MuJoCo world frame of the model built by
:mod:`blend_rl.envs.drumkit.wam`, so these functions give world poses directly. Joint angle 0 is DH
``theta = 0`` (no offsets), at which the arm points straight up.

Tool frames
-----------
* 7-DoF: the frame after DH row 7 (0.06 m beyond the wrist centre along the J7 axis).
* 4-DoF: rows 1-4 followed by ``Tz(tool_d)`` with ``tool_d = 0.35`` m (Barrett's 4-DoF tool plate).

The drumstick points along the tool frame's +z axis, so the stick tip is
``mount @ [0, 0, stick_length, 1]`` (:func:`tip_position`).
"""

from __future__ import annotations

import numpy as np

# (a [m], alpha [rad], d [m]) per joint, from the Barrett WAM manual's DH table.
DH_ROWS: tuple[tuple[float, float, float], ...] = (
    (0.0, -np.pi / 2, 0.0),
    (0.0, np.pi / 2, 0.0),
    (0.045, -np.pi / 2, 0.55),
    (-0.045, np.pi / 2, 0.0),
    (0.0, -np.pi / 2, 0.3),
    (0.0, np.pi / 2, 0.0),
    (0.0, 0.0, 0.06),
)

#: Distance of the 4-DoF tool frame beyond DH frame 4 along its z axis (replaces the wrist).
TOOL_D_4DOF = 0.35

# (low, high) in rad, Barrett WAM manual. J5's range is asymmetric because of the wrist's cable routing.
JOINT_LIMITS: np.ndarray = np.array(
    [
        [-2.6, 2.6],
        [-2.0, 2.0],
        [-2.8, 2.8],
        [-0.9, 3.1],
        [-4.76, 1.24],
        [-1.6, 1.6],
        [-3.0, 3.0],
    ]
)
JOINT_LIMITS.setflags(write=False)  # a shared module constant: make accidental in-place edits fail loudly


def joint_limits(dof: int = 7) -> np.ndarray:
    """Joint limits ``(dof, 2)`` (a copy) for a 4- or 7-DoF arm."""
    _check_dof(dof)
    return JOINT_LIMITS[:dof].copy()


def _check_dof(dof: int) -> None:
    if dof not in (4, 7):
        raise ValueError(f"dof must be 4 or 7 (the Barrett WAM comes in these two versions), got {dof!r}")


def dh_transform(theta: float, a: float, alpha: float, d: float) -> np.ndarray:
    """Homogeneous 4x4 ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` of one standard DH row."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_transform_batch(theta: np.ndarray, a: float, alpha: float, d: float) -> np.ndarray:
    """:func:`dh_transform` for an array of angles: shape ``theta.shape + (4, 4)``."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros(theta.shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st * ca
    out[..., 0, 2] = st * sa
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -ct * sa
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def _tool_d(dof: int, tool_d: float | None) -> float:
    # The 7-DoF tool frame is DH row 7 itself; only the 4-DoF arm needs an extra translation.
    if tool_d is None:
        return TOOL_D_4DOF if dof == 4 else 0.0
    return float(tool_d)


def _check_q(q: np.ndarray, dof: int) -> None:
    if q.shape[-1] != dof:
        raise ValueError(f"expected {dof} joint angles for a {dof}-DoF arm, got shape {q.shape}")


def forward_kinematics(q, dof: int = 7, tool_d: float | None = None) -> np.ndarray:
    """World (= arm base) pose 4x4 of the stick mount (the DH tool frame) at joint angles ``q``.

    ``tool_d`` is an extra translation along the last frame's z axis: default ``0.35`` m for the 4-DoF
    arm (Barrett's 4-DoF tool frame) and ``0`` for the 7-DoF arm (whose DH row 7 already ends at the
    tool plate).
    """
    _check_dof(dof)
    q = np.asarray(q, dtype=float)
    _check_q(q, dof)
    if q.ndim != 1:
        raise ValueError(f"forward_kinematics takes one configuration; use forward_kinematics_batch for {q.shape}")
    T = np.eye(4)
    for theta, (a, alpha, d) in zip(q, DH_ROWS[:dof], strict=True):
        T = T @ dh_transform(theta, a, alpha, d)
    extra = _tool_d(dof, tool_d)
    if extra:
        T = T @ _tz(extra)
    return T


def forward_kinematics_batch(q, dof: int = 7, tool_d: float | None = None) -> np.ndarray:
    """Vectorised :func:`forward_kinematics`: ``q`` of shape ``(..., dof)`` gives ``(..., 4, 4)``."""
    _check_dof(dof)
    q = np.asarray(q, dtype=float)
    _check_q(q, dof)
    T = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4)).copy()
    for i, (a, alpha, d) in enumerate(DH_ROWS[:dof]):
        T = T @ dh_transform_batch(q[..., i], a, alpha, d)
    extra = _tool_d(dof, tool_d)
    if extra:
        T = T @ _tz(extra)
    return T


def tip_position(q, dof: int = 7, stick_length: float = 0.4, tool_d: float | None = None) -> np.ndarray:
    """World position of the stick tip centre, ``(..., 3)``; works for one or a batch of configurations."""
    T = forward_kinematics_batch(np.asarray(q, dtype=float), dof=dof, tool_d=tool_d)
    return T[..., :3, 3] + stick_length * T[..., :3, 2]


def tip_ik(
    target,
    q0,
    dof: int = 7,
    stick_length: float = 0.4,
    tool_d: float | None = None,
    active: tuple[int, ...] | None = None,
    iters: int = 200,
    damping: float = 1e-3,
    tol: float = 1e-6,
) -> np.ndarray:
    """Joint angles near ``q0`` that put the stick tip at ``target`` (damped least squares, position only).

    Only the joints listed in ``active`` (0-based; default all) move, the rest keep their ``q0`` value:
    freezing e.g. J3, J5, J7 keeps the solution in a "natural" drumming posture instead of drifting
    along the redundant null space. The result is clipped to :data:`JOINT_LIMITS`; check the residual
    with :func:`tip_position` if reachability matters.
    """
    target = np.asarray(target, dtype=float)
    q = np.array(q0, dtype=float)
    _check_dof(dof)
    _check_q(q, dof)
    idx = np.arange(dof) if active is None else np.asarray(active, dtype=int)
    lo, hi = JOINT_LIMITS[:dof, 0], JOINT_LIMITS[:dof, 1]
    eps = 1e-6
    for _ in range(iters):
        p = tip_position(q, dof, stick_length, tool_d)
        err = target - p
        if np.linalg.norm(err) < tol:
            break
        # Finite-difference Jacobian: cheap at 7 joints and keeps this module free of derivative code.
        qs = np.repeat(q[None], len(idx), axis=0)
        qs[np.arange(len(idx)), idx] += eps
        J = ((tip_position(qs, dof, stick_length, tool_d) - p) / eps).T  # (3, n_active)
        dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(3), err)
        q[idx] = np.clip(q[idx] + dq, lo[idx], hi[idx])
    return q


def _tz(d: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = d
    return T
