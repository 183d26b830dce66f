"""The ProMP basis: normalised Gaussian radial basis functions over the phase and their derivative, stacked into
``Psi(z)`` for positions (and velocities); conventions in :mod:`blend_rl.promp`."""

from __future__ import annotations

import math

import torch
from torch import Tensor

# ------------------------------------------------------------------------------------------------------------
# Basis functions
# ------------------------------------------------------------------------------------------------------------


def default_width(n_basis: int, overlap: float = 0.7) -> float:
    """Bandwidth ``h`` at which neighbouring basis functions cross at ``overlap`` times their peak.

    Two Gaussians with centres ``s = 1 / (n_basis - 1)`` apart meet half-way, where each has the value
    ``exp(-(s/2)^2 / (2h))``; setting that to ``overlap`` gives ``h = -s^2 / (8 ln overlap)``. Defining the
    width through the overlap keeps the regression equally well conditioned whatever ``n_basis`` is.
    (``movement_primitives`` uses the same formula with ``s = 1 / n_basis``; pass its ``h`` explicitly to
    reproduce it.)
    """
    if not 0.0 < overlap < 1.0:
        raise ValueError(f"overlap must lie in (0, 1), got {overlap!r}")
    spacing = 1.0 / (n_basis - 1) if n_basis > 1 else 1.0
    return -(spacing**2) / (8.0 * math.log(overlap))


def rbf_basis(phase: Tensor | float, n_basis: int, width: float) -> tuple[Tensor, Tensor]:
    """Normalised Gaussian RBFs and their phase derivative at ``phase`` (..., ) -> two tensors (..., n_basis).

    ``phi_i(z) = b_i(z) / sum_j b_j(z)`` with ``b_i(z) = exp(-(z - c_i)^2 / (2 width))`` and centres
    ``c_i`` evenly spaced on [0, 1]; ``phi`` sums to 1 at every phase. The second output is ``d phi / dz``
    (phase units; multiply by ``1 / duration`` for a time derivative). Phases outside [0, 1] are allowed:
    the normalisation makes the basis saturate to the first/last function rather than vanish.
    """
    phase = torch.as_tensor(phase)
    if not phase.is_floating_point():
        phase = phase.to(torch.get_default_dtype())
    centers = torch.linspace(0.0, 1.0, n_basis, dtype=phase.dtype, device=phase.device)
    diff = phase.unsqueeze(-1) - centers
    # The normalised basis is exactly a softmax over the Gaussian exponents. Shifting by the largest
    # exponent before exp() (the softmax trick) never divides 0/0, even far outside [0, 1] or for tiny
    # widths where every raw b_i underflows. Written out rather than torch.softmax: on a 2-core box the
    # fused kernel's thread start-up took ~7 ms for a (30, 5) input, against ~10 us for these four ops.
    logits = diff.square() / (-2.0 * width)
    unnorm = (logits - logits.amax(dim=-1, keepdim=True).detach()).exp()
    phi = unnorm / unnorm.sum(dim=-1, keepdim=True)
    # Quotient rule in softmax form: d phi_i/dz = phi_i (a_i - sum_j phi_j a_j), with a_i = d logit_i/dz.
    # Same value as (b_i' S - b_i S') / S^2 but without the cancellation of two large terms.
    slope = diff / (-width)
    dphi = phi * (slope - (phi * slope).sum(dim=-1, keepdim=True))
    return phi, dphi


def _stacked_basis(phase: Tensor, n_basis: int, width: float, duration: float, with_velocities: bool) -> Tensor:
    """Rows of one joint's basis block: (..., A, n_basis) with A = 1 (positions) or 2 (+velocities)."""
    phi, dphi = rbf_basis(phase, n_basis, width)
    if not with_velocities:
        return phi.unsqueeze(-2)
    return torch.stack([phi, dphi / duration], dim=-2)


def basis_matrix(
    phase: Tensor | float,
    n_dof: int,
    n_basis: int,
    width: float,
    duration: float = 1.0,
    with_velocities: bool = True,
) -> Tensor:
    """Multi-DoF basis ``Psi(z)``: (..., D, n_dof * n_basis), D = 2 n_dof with velocities, else n_dof.

    Row ``d`` holds joint d's position basis in columns ``d*n_basis:(d+1)*n_basis``; with velocities, row
    ``n_dof + d`` holds ``d phi / dz / duration`` in the same columns (positions-first layout, see module
    docstring). So ``Psi(z) @ w`` is the state ``y(z)`` of weight vector ``w``.
    """
    phase = torch.as_tensor(phase)
    rows = _stacked_basis(phase, n_basis, width, duration, with_velocities)  # (..., A, n)
    eye = torch.eye(n_dof, dtype=rows.dtype, device=rows.device)
    # Psi[..., a, d, e, n] = rows[..., a, n] * [d == e]: joint d only sees its own weight block.
    psi = torch.einsum("...an,de->...aden", rows, eye)
    return psi.reshape(*rows.shape[:-2], rows.shape[-2] * n_dof, n_dof * n_basis)


def _check_basis(n_basis: int, width: float) -> None:
    if int(n_basis) != n_basis or n_basis < 1:
        raise ValueError(f"n_basis must be a positive integer, got {n_basis!r}")
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"basis width (bandwidth h) must be a positive finite number, got {width!r}")
