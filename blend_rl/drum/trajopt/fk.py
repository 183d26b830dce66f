"""The arm's forward kinematics in torch (the stick tip, differentiable): what the objective's clearance and
strike terms are computed on.
"""

from __future__ import annotations

import math

import torch

from blend_rl.envs.drumkit.kinematics import DH_ROWS, TOOL_D_4DOF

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
