"""Small linear-algebra helpers of the ProMPs: Cholesky with a readable error, the Gaussian log-density, covariance
arguments (scalar / diagonal / full) and the symmetric matrix square root."""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor

_LOG_2PI = math.log(2.0 * math.pi)


# ------------------------------------------------------------------------------------------------------------
# Small linear-algebra helpers
# ------------------------------------------------------------------------------------------------------------


def _cholesky(cov: Tensor, what: str) -> Tensor:
    """Lower Cholesky factor with an error that says what to change when ``cov`` is not positive definite."""
    try:
        return torch.linalg.cholesky(cov)
    except torch.linalg.LinAlgError as exc:
        raise ValueError(
            f"{what} is not positive definite, so its Gaussian density is undefined. Increase the ProMP's "
            "observation noise `sigma_y` or the weight-covariance regulariser `cov_reg` (or the via-point "
            "covariance when conditioning)."
        ) from exc


def mvn_log_prob(y: Tensor, mean: Tensor, cov: Tensor) -> Tensor:
    """Log-density of ``N(mean, cov)`` at ``y`` with broadcasting over all leading dimensions.

    ``y`` (..., D), ``mean`` (..., D) and ``cov`` (..., D, D) broadcast against each other, so one marginal
    per phase (T, D, D) can score a whole batch of rollouts (B, T, D) without copying the covariance.
    Uses a Cholesky factor and a triangular solve (the ``torch.distributions.MultivariateNormal`` recipe):
    no explicit inverse or determinant, which would lose precision for the near-singular covariances that
    ProMPs fitted from few demonstrations produce.
    """
    dim = y.shape[-1]
    chol = _cholesky(cov, "The marginal covariance")
    diff = y - mean
    batch = torch.broadcast_shapes(diff.shape[:-1], chol.shape[:-2])
    # Batch dims that only the states have (e.g. B rollouts scored against T per-step marginals) become
    # extra right-hand-side columns of one triangular solve per marginal, instead of B copies of each
    # Cholesky factor: the same trick as torch.distributions' batched Mahalanobis distance.
    n_lead = len(batch) - (chol.ndim - 2)
    lead, tail = batch[:n_lead], batch[n_lead:]
    n_cols = math.prod(lead)
    rhs = diff.expand(*batch, dim).reshape(n_cols, *tail, dim).movedim(0, -1)  # (*tail, D, n_cols)
    white = torch.linalg.solve_triangular(chol.expand(*tail, dim, dim), rhs, upper=False)
    maha = white.square().sum(-2).movedim(-1, 0).reshape(batch)
    half_log_det = chol.diagonal(dim1=-2, dim2=-1).log().sum(-1)
    return -0.5 * (dim * _LOG_2PI + maha) - half_log_det


def _as_cov(value: Any, dim: int, name: str, dtype: torch.dtype, device: torch.device | None) -> Tensor:
    """Turn a scalar (isotropic), a vector (diagonal) or a matrix into a (dim, dim) covariance tensor."""
    cov = torch.as_tensor(value, dtype=dtype, device=device)
    if cov.ndim == 0:
        return cov * torch.eye(dim, dtype=dtype, device=device)
    if cov.ndim == 1 and cov.shape[0] == dim:
        return torch.diag(cov)
    if cov.shape == (dim, dim):
        return cov
    raise ValueError(
        f"{name} must be a scalar, a vector of length {dim} or a ({dim}, {dim}) matrix, got shape {tuple(cov.shape)}"
    )


def _matrix_sqrt(cov: Tensor) -> Tensor:
    """A factor ``L`` with ``L L^T = cov`` that also exists for singular (PSD) ``cov``.

    Cholesky first (cheap, exact); Sigma_w from fewer demos than weights with ``cov_reg = 0`` is singular,
    so fall back to an eigendecomposition with negative round-off eigenvalues clipped to zero.
    """
    chol, info = torch.linalg.cholesky_ex(cov)
    if int(info) == 0:
        return chol
    evals, evecs = torch.linalg.eigh(cov)
    return evecs * evals.clamp_min(0.0).sqrt().unsqueeze(-2)
