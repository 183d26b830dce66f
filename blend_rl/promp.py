"""Probabilistic Movement Primitives (ProMPs; Paraschos et al. 2013, thesis Sec. 2.4, Eqs. 2.11-2.14).

A ProMP is a Gaussian over the weights ``w`` of a linear basis-function model of a trajectory. With phase
``z`` in [0, 1] (``z = t / duration``), normalised Gaussian radial basis functions ``phi(z)`` and their phase
derivative, the state at phase ``z`` is ``y = Psi(z) w + eps``, ``eps ~ N(0, Sigma_y)``, and marginalising
``w ~ N(mu_w, Sigma_w)`` gives the per-step marginal of Eq. 2.12::

    p(y | z) = N(y | Psi(z) mu_w, Psi(z) Sigma_w Psi(z)^T + Sigma_y)

Conventions (shared by every function here):

* ``n_dof`` joints, ``n_basis`` basis functions per joint, ``K = n_dof * n_basis`` weights, ordered per joint
  (``w = [w_1, ..., w_n_dof]``, the thesis's concatenation), i.e. ``w.view(n_dof, n_basis)[d]`` is joint d.
* State layout is **positions first**: ``y = [q_1..q_n_dof]`` (positions only, ``D = n_dof``) or
  ``y = [q_1..q_n_dof, qdot_1..qdot_n_dof]`` (positions + velocities, ``D = 2 n_dof``), the layout of a
  simulator's ``(qpos, qvel)``. The thesis writes the same model with rows interleaved per joint
  (``[q_1, qdot_1, q_2, qdot_2, ...]``) so that ``Psi`` is literally block-diagonal; ours is a row
  permutation of it, so every density value is identical.
* Basis width ``width`` is the thesis's bandwidth ``h`` in ``exp(-(z - c_i)^2 / (2 h))``: a variance in
  phase units, not a standard deviation.
* Velocities are time derivatives: ``d phi / dt = d phi / dz * dz/dt`` with ``dz/dt = 1 / duration``.
* ``Sigma_y`` and ``Sigma_w`` are covariances (variance units), never standard deviations.

Everything on the evaluation path (basis, marginals, ``log_prob``, sampling, conditioning) is pure torch, is
differentiable with autograd, and runs on the dtype/device of the stored parameters (float64 by default),
so a ProMP moved with :meth:`ProMP.to` works on CUDA without host round trips.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

from blend_rl.versioned import FileFormat

__all__ = [
    "ProMP",
    "basis_matrix",
    "default_width",
    "fit_weights",
    "mvn_log_prob",
    "rbf_basis",
]

FORMAT = FileFormat(
    "blend_rl.promp.ProMP",
    1,
    what="saved ProMP",
    fix="fit it again (ProMP.fit) and save it with ProMP.save",
)
_LOG_2PI = math.log(2.0 * math.pi)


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


# ------------------------------------------------------------------------------------------------------------
# Fitting from demonstrations (Eqs. 2.13 and 2.14)
# ------------------------------------------------------------------------------------------------------------


def _check_finite(x: Tensor, what: str) -> None:
    if not bool(torch.isfinite(x).all()):
        n_bad = int((~torch.isfinite(x)).sum())
        raise ValueError(f"{what} contains {n_bad} NaN/inf value(s); clean or drop that demonstration before fitting")


def _as_demo_list(items: Any, name: str) -> list[Any]:
    """Accept a list/tuple of per-demo arrays, or one stacked (N, ...) array of equal-length demos."""
    if isinstance(items, Sequence) and not isinstance(items, (str, bytes)):
        return list(items)
    if hasattr(items, "ndim") and hasattr(items, "shape"):
        expected = 3 if name == "demos" else 2
        if items.ndim != expected:
            layout = "(N, T, n_dof)" if name == "demos" else "(N, T)"
            raise ValueError(
                f"{name} given as one array must have shape {layout}, got shape {tuple(items.shape)}; "
                "for demos of different lengths pass a list with one array per demonstration"
            )
        return list(items)
    raise ValueError(f"{name} must be a list of arrays/tensors (one per demonstration), got {type(items)}")


def _prepare_demos(
    demos: Any,
    times: Any,
    phases: Any,
    dtype: torch.dtype,
    device: torch.device | str | None,
) -> tuple[list[Tensor], list[Tensor], list[float]]:
    """Validate demonstrations and return (phases_i (T_i,), positions_i (T_i, n_dof), durations_i)."""
    if times is not None and phases is not None:
        raise ValueError("pass either `times` (phase-normalised per demo) or `phases`, not both")
    demo_list = _as_demo_list(demos, "demos")
    n_demos = len(demo_list)
    if n_demos < 2:
        raise ValueError(
            f"need at least 2 demonstrations to estimate the weight covariance Sigma_w (Eq. 2.14), "
            f"got {n_demos}; record more demonstrations"
        )
    stamps = times if times is not None else phases
    stamp_name = "times" if times is not None else "phases"
    if stamps is not None:
        stamp_list = _as_demo_list(stamps, stamp_name)
        if len(stamp_list) != n_demos:
            raise ValueError(
                f"`{stamp_name}` has {len(stamp_list)} entries but there are {n_demos} demos; "
                "give one 1-D array per demonstration"
            )

    ys: list[Tensor] = []
    zs: list[Tensor] = []
    durations: list[float] = []
    n_dof = None
    for i, demo in enumerate(demo_list):
        y = torch.as_tensor(demo, dtype=dtype, device=device)
        if y.ndim != 2 or y.shape[0] < 2 or y.shape[1] < 1:
            want = "(T_i, n_dof)" if n_dof is None else f"(T_i, {n_dof})"
            hint = " (for one DoF use y[:, None])" if y.ndim == 1 else ""
            raise ValueError(
                f"demo {i} has shape {tuple(y.shape)}, expected {want} positions with T_i >= 2 time steps{hint}"
            )
        if n_dof is None:
            n_dof = y.shape[1]
        elif y.shape[1] != n_dof:
            raise ValueError(
                f"demo {i} has shape {tuple(y.shape)}, expected (T_i, {n_dof}): all demos must have the "
                f"same number of DoFs as demo 0"
            )
        _check_finite(y, f"demo {i} positions")

        n_steps = y.shape[0]
        if stamps is None:
            # No time stamps: assume uniform sampling over the movement.
            z = torch.linspace(0.0, 1.0, n_steps, dtype=dtype, device=device)
            duration = 1.0
        else:
            s = torch.as_tensor(stamp_list[i], dtype=dtype, device=device)
            if s.shape != (n_steps,):
                raise ValueError(
                    f"{stamp_name}[{i}] has shape {tuple(s.shape)}, expected ({n_steps},) to match demo {i} "
                    f"of shape {tuple(y.shape)}"
                )
            _check_finite(s, f"{stamp_name}[{i}]")
            if not bool((s[1:] > s[:-1]).all()):
                raise ValueError(f"{stamp_name}[{i}] must be strictly increasing")
            if times is not None:
                # Phase-normalise each demo separately: demos of different speed or length all map onto
                # z in [0, 1], which is what makes their weight vectors comparable (thesis: z_0=0, z_T=1).
                duration = float(s[-1] - s[0])
                z = (s - s[0]) / duration
            else:
                if bool((s < 0).any()) or bool((s > 1).any()):
                    raise ValueError(f"phases[{i}] must lie in [0, 1]; pass raw time stamps as `times`")
                z = s
                duration = 1.0
        ys.append(y)
        zs.append(z)
        durations.append(duration)
    return zs, ys, durations


def _ridge_weights(zs: list[Tensor], ys: list[Tensor], n_basis: int, width: float, ridge: float) -> Tensor:
    """Eq. 2.13 for every demo and joint at once: (N, n_dof * n_basis) weights, joint-major."""
    n_demos, n_dof = len(ys), ys[0].shape[1]
    dtype, device = ys[0].dtype, ys[0].device
    # Demos of different lengths are zero-padded to one batch: an all-zero row of the design matrix with a
    # zero target adds nothing to a least-squares objective, so padding is exact and the whole fit is one
    # batched solve instead of N small ones.
    t_max = max(y.shape[0] for y in ys)
    z_pad = torch.zeros(n_demos, t_max, dtype=dtype, device=device)
    y_pad = torch.zeros(n_demos, t_max, n_dof, dtype=dtype, device=device)
    mask = torch.zeros(n_demos, t_max, 1, dtype=dtype, device=device)
    for i, (z, y) in enumerate(zip(zs, ys)):
        z_pad[i, : len(z)] = z
        y_pad[i, : len(z)] = y
        mask[i, : len(z)] = 1.0
    phi = rbf_basis(z_pad, n_basis, width)[0] * mask  # (N, T, n)
    # Psi is block-diagonal with the same block per joint, so (Psi^T Psi + lambda I)^-1 Psi^T Y decouples
    # into one n_basis-sized problem per joint sharing the design matrix phi: solve them as one multi-RHS
    # problem. We solve the equivalent augmented least squares [phi; sqrt(lambda) I] w = [y; 0] instead of
    # forming phi^T phi, whose condition number is the square of phi's: same minimiser as the thesis
    # formula, but it stays accurate with lambda = 1e-12 and strongly overlapping bases.
    eye = math.sqrt(ridge) * torch.eye(n_basis, dtype=dtype, device=device)
    design = torch.cat([phi, eye.expand(n_demos, n_basis, n_basis)], dim=1)
    target = torch.cat([y_pad, y_pad.new_zeros(n_demos, n_basis, n_dof)], dim=1)
    if ridge > 0:
        # The sqrt(lambda) I block gives the augmented matrix full column rank (R's singular values are
        # >= sqrt(lambda)), so a plain batched QR is exact and, unlike batched lstsq (a per-matrix loop),
        # vectorised on CPU and GPU alike.
        q, r = torch.linalg.qr(design)
        sol = torch.linalg.solve_triangular(r, q.transpose(1, 2) @ target, upper=True)
    else:
        # lambda = 0: phi may be rank deficient; take the minimum-norm least-squares solution instead.
        driver = "gelsd" if device.type == "cpu" else None  # CUDA only implements "gels"
        sol = torch.linalg.lstsq(design, target, driver=driver).solution
    return sol.transpose(1, 2).reshape(n_demos, n_dof * n_basis)  # (N, n, n_dof) -> joint-major


def fit_weights(
    demos: Any,
    *,
    times: Any = None,
    phases: Any = None,
    n_basis: int = 10,
    width: float | None = None,
    ridge: float = 1e-12,
    dtype: torch.dtype = torch.float64,
    device: torch.device | str | None = None,
) -> Tensor:
    """Per-demonstration weights by ridge regression (Eq. 2.13): (N, n_dof * n_basis).

    ``demos`` is a list of position arrays (T_i, n_dof) (lengths may differ) or one (N, T, n_dof) array.
    Give each demo's ``times`` (T_i,) to phase-normalise it to [0, 1], or its ``phases`` in [0, 1]
    directly; with neither, samples are taken as uniformly spaced in phase. ``width`` defaults to
    :func:`default_width`.
    """
    width = default_width(n_basis) if width is None else float(width)
    _check_basis(n_basis, width)
    if ridge < 0:
        raise ValueError(f"ridge must be >= 0, got {ridge!r}")
    zs, ys, _ = _prepare_demos(demos, times, phases, dtype, device)
    return _ridge_weights(zs, ys, n_basis, width, ridge)


def _check_basis(n_basis: int, width: float) -> None:
    if int(n_basis) != n_basis or n_basis < 1:
        raise ValueError(f"n_basis must be a positive integer, got {n_basis!r}")
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"basis width (bandwidth h) must be a positive finite number, got {width!r}")


# ------------------------------------------------------------------------------------------------------------
# The ProMP
# ------------------------------------------------------------------------------------------------------------


class ProMP:
    """A ProMP: Gaussian weight distribution ``N(mu_w, Sigma_w)`` plus basis settings and noise ``Sigma_y``.

    Immutable by convention: :meth:`condition` and :meth:`to` return new objects, so a ProMP shared between
    reward functions cannot change under their feet. Build one with :meth:`fit` (from demonstrations),
    :meth:`from_weights` (from weight samples) or the constructor (from a known distribution).

    Args:
        mu_w: weight mean (n_dof * n_basis,), joint-major.
        sigma_w: weight covariance (n_dof * n_basis, n_dof * n_basis).
        n_dof: number of joints.
        n_basis: basis functions per joint.
        width: basis bandwidth ``h`` (a variance in phase units); default :func:`default_width`.
        duration: movement duration in time units; sets ``dz/dt = 1/duration`` for velocities.
        sigma_y: observation noise covariance over positions+velocities (2 n_dof, 2 n_dof); a scalar
            means ``sigma_y * I``, a vector of length 2 n_dof a diagonal. Default 0 (the thesis's
            ``lim Sigma_y -> 0`` used for the drumming reward, Sec. 6).
    """

    def __init__(
        self,
        mu_w: Tensor,
        sigma_w: Tensor,
        n_dof: int,
        n_basis: int,
        width: float | None = None,
        duration: float = 1.0,
        sigma_y: Tensor | float = 0.0,
    ) -> None:
        mu_w = torch.as_tensor(mu_w)
        if not mu_w.is_floating_point():
            mu_w = mu_w.to(torch.float64)
        self.n_dof = int(n_dof)
        self.n_basis = int(n_basis)
        self.width = default_width(self.n_basis) if width is None else float(width)
        _check_basis(self.n_basis, self.width)
        self.duration = float(duration)
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be a positive finite number, got {duration!r}")
        k = self.n_dof * self.n_basis
        sigma_w = torch.as_tensor(sigma_w, dtype=mu_w.dtype, device=mu_w.device)
        if mu_w.shape != (k,):
            raise ValueError(f"mu_w must have shape ({k},) = (n_dof * n_basis,), got {tuple(mu_w.shape)}")
        if sigma_w.shape != (k, k):
            raise ValueError(f"sigma_w must have shape ({k}, {k}), got {tuple(sigma_w.shape)}")
        self.mu_w = mu_w
        # Symmetrise: round-off asymmetry would otherwise make Cholesky of the marginals fail spuriously.
        self.sigma_w = 0.5 * (sigma_w + sigma_w.transpose(-1, -2))
        self.sigma_y = _as_cov(sigma_y, 2 * self.n_dof, "sigma_y", mu_w.dtype, mu_w.device)

    # ---- construction --------------------------------------------------------------------------------------

    @classmethod
    def from_weights(
        cls,
        weights: Tensor,
        n_dof: int,
        n_basis: int,
        width: float | None = None,
        *,
        cov_reg: float = 1e-8,
        duration: float = 1.0,
        sigma_y: Tensor | float = 0.0,
    ) -> ProMP:
        """Gaussian over weight samples (N, n_dof * n_basis) by Eq. 2.14, plus ``cov_reg * I``.

        Eq. 2.14 is the maximum-likelihood (1/N) covariance. With fewer demonstrations than weights it is
        singular, so ``cov_reg`` (default 1e-8) is added to its diagonal to keep every marginal density
        finite; set it to 0 for the bare estimate.
        """
        weights = torch.as_tensor(weights)
        k = n_dof * n_basis
        if weights.ndim != 2 or weights.shape[1] != k:
            raise ValueError(f"weights must have shape (N, {k}) = (N, n_dof * n_basis), got {tuple(weights.shape)}")
        if weights.shape[0] < 2:
            raise ValueError(
                f"need at least 2 weight samples / demonstrations to estimate a covariance, got {weights.shape[0]}"
            )
        _check_finite(weights, "weights")
        if cov_reg < 0:
            raise ValueError(f"cov_reg must be >= 0, got {cov_reg!r}")
        mu_w = weights.mean(0)
        centred = weights - mu_w
        sigma_w = centred.transpose(0, 1) @ centred / weights.shape[0]
        sigma_w = sigma_w + cov_reg * torch.eye(k, dtype=weights.dtype, device=weights.device)
        return cls(mu_w, sigma_w, n_dof, n_basis, width, duration, sigma_y)

    @classmethod
    def fit(
        cls,
        demos: Any,
        *,
        times: Any = None,
        phases: Any = None,
        n_basis: int = 10,
        width: float | None = None,
        ridge: float = 1e-12,
        cov_reg: float = 1e-8,
        sigma_y: Tensor | float = 0.0,
        duration: float | None = None,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> ProMP:
        """Fit a ProMP to position demonstrations (Eqs. 2.13, 2.14).

        Args:
            demos: list of position arrays (T_i, n_dof), lengths may differ; or one (N, T, n_dof) array.
                At least 2 demos.
            times: optional per-demo time stamps (T_i,); each demo is phase-normalised to [0, 1].
            phases: optional per-demo phases (T_i,) in [0, 1] (instead of ``times``). With neither, samples
                are uniformly spaced in phase.
            n_basis, width: basis settings (``width`` defaults to :func:`default_width`).
            ridge: ridge factor lambda of Eq. 2.13 (thesis: 1e-12).
            cov_reg: added to the diagonal of Sigma_w (see :meth:`from_weights`).
            sigma_y: observation noise covariance (see class docstring).
            duration: movement duration for velocities; default the mean demo duration when ``times`` are
                given, else 1 (velocities per unit phase).
            dtype, device: where the parameters live (float64 by default).
        """
        width = default_width(n_basis) if width is None else float(width)
        _check_basis(n_basis, width)
        if ridge < 0:
            raise ValueError(f"ridge must be >= 0, got {ridge!r}")
        zs, ys, durations = _prepare_demos(demos, times, phases, dtype, device)
        weights = _ridge_weights(zs, ys, n_basis, width, ridge)
        if duration is None:
            duration = sum(durations) / len(durations)
        return cls.from_weights(
            weights, ys[0].shape[1], n_basis, width, cov_reg=cov_reg, duration=duration, sigma_y=sigma_y
        )

    # ---- properties ----------------------------------------------------------------------------------------

    @property
    def dtype(self) -> torch.dtype:
        """Floating dtype of the parameters; every output uses it."""
        return self.mu_w.dtype

    @property
    def device(self) -> torch.device:
        """Device of the parameters; every output lives there."""
        return self.mu_w.device

    @property
    def n_weights(self) -> int:
        """Total number of weights, ``n_dof * n_basis``."""
        return self.n_dof * self.n_basis

    def __repr__(self) -> str:
        return (
            f"ProMP(n_dof={self.n_dof}, n_basis={self.n_basis}, width={self.width:.4g}, "
            f"duration={self.duration:.4g}, dtype={self.dtype}, device={self.device})"
        )

    def _tensor(self, x: Any) -> Tensor:
        # .to() rather than re-wrapping keeps the autograd graph of tensor inputs (e.g. a policy's actions).
        if isinstance(x, Tensor):
            return x.to(device=self.device, dtype=self.dtype)
        return torch.as_tensor(x, dtype=self.dtype, device=self.device)

    def _infer_velocities(self, dim: int, with_velocities: bool | None, what: str) -> bool:
        if with_velocities is None:
            if dim == self.n_dof:
                return False
            if dim == 2 * self.n_dof:
                return True
        else:
            if dim == (2 if with_velocities else 1) * self.n_dof:
                return with_velocities
        raise ValueError(
            f"{what} has last dimension {dim}; this ProMP has n_dof={self.n_dof}, so expected {self.n_dof} "
            f"(positions) or {2 * self.n_dof} (positions then velocities)"
        )

    # ---- evaluation ----------------------------------------------------------------------------------------

    def basis_matrix(self, phase: Tensor | float, with_velocities: bool = True) -> Tensor:
        """``Psi(z)`` (..., D, n_weights) with this ProMP's basis and duration (see :func:`basis_matrix`)."""
        return basis_matrix(self._tensor(phase), self.n_dof, self.n_basis, self.width, self.duration, with_velocities)

    def marginal(
        self, phase: Tensor | float, with_velocities: bool = False, include_noise: bool = True
    ) -> tuple[Tensor, Tensor]:
        """Per-step marginal of Eq. 2.12 at phases (...,): mean (..., D) and covariance (..., D, D).

        ``D = n_dof`` (positions) or ``2 n_dof`` (positions then velocities). ``include_noise=False`` drops
        ``Sigma_y`` (the distribution of the noise-free trajectory ``Psi w``).
        """
        phase = self._tensor(phase)
        rows = _stacked_basis(phase, self.n_basis, self.width, self.duration, with_velocities)
        n_rows = rows.shape[-2]
        batch = rows.shape[:-2]
        dim = n_rows * self.n_dof
        # Exploit the block structure of Psi instead of multiplying dense (D x K) matrices: joint d's rows
        # only touch weight block d, which saves a factor n_dof in time and memory.
        mu = self.mu_w.reshape(self.n_dof, self.n_basis)
        mean = torch.einsum("...an,dn->...ad", rows, mu).reshape(*batch, dim)
        sig = self.sigma_w.reshape(self.n_dof, self.n_basis, self.n_dof, self.n_basis)
        half = torch.einsum("...bm,dnem->...dneb", rows, sig)  # Sigma_w Psi^T, per block
        cov = torch.einsum("...an,...dneb->...adbe", rows, half).reshape(*batch, dim, dim)
        if include_noise:
            cov = cov + self.sigma_y[:dim, :dim]
        return mean, cov

    def mean_trajectory(self, phase: Tensor | float, with_velocities: bool = False) -> Tensor:
        """Mean state ``Psi(z) mu_w`` at phases (...,): (..., D)."""
        phase = self._tensor(phase)
        rows = _stacked_basis(phase, self.n_basis, self.width, self.duration, with_velocities)
        mean = torch.einsum("...an,dn->...ad", rows, self.mu_w.reshape(self.n_dof, self.n_basis))
        return mean.reshape(*rows.shape[:-2], -1)

    def cov_trajectory(
        self, phase: Tensor | float, with_velocities: bool = False, include_noise: bool = True
    ) -> Tensor:
        """Per-step covariance ``Psi Sigma_w Psi^T (+ Sigma_y)`` at phases (...,): (..., D, D)."""
        return self.marginal(phase, with_velocities, include_noise)[1]

    def distribution(
        self, phase: Tensor | float, with_velocities: bool = False
    ) -> torch.distributions.MultivariateNormal:
        """Per-step marginals as a batched ``MultivariateNormal`` (batch shape = phase shape).

        Worth using when the same phases are scored many times (e.g. a fixed time grid in a reward): the
        Cholesky factor is computed once here instead of in every :meth:`log_prob` call.
        """
        mean, cov = self.marginal(phase, with_velocities)
        chol = _cholesky(cov, "The marginal covariance")
        return torch.distributions.MultivariateNormal(mean, scale_tril=chol, validate_args=False)

    def log_prob(self, y: Tensor, phase: Tensor | float, with_velocities: bool | None = None) -> Tensor:
        """``log p(y | z)`` of Eq. 2.12 for states ``y`` (..., D) at phases ``z`` (...,), batched.

        Batch shapes broadcast: phases (T,) with states (B, T, D) computes T marginals and scores all
        B * T states. ``D`` is ``n_dof`` (positions) or ``2 n_dof`` (positions then velocities), inferred
        from ``y`` unless ``with_velocities`` is given. Differentiable w.r.t. ``y``, ``phase`` and the
        parameters; computed in the ProMP's dtype on its device (inputs are cast, gradients still flow).
        """
        y = self._tensor(y)
        with_velocities = self._infer_velocities(y.shape[-1], with_velocities, "y")
        mean, cov = self.marginal(phase, with_velocities)
        return mvn_log_prob(y, mean, cov)

    # ---- sampling ------------------------------------------------------------------------------------------

    def sample_weights(self, n_samples: int, generator: torch.Generator | None = None) -> Tensor:
        """Draw weight vectors ``w ~ N(mu_w, Sigma_w)``: (n_samples, n_weights)."""
        factor = _matrix_sqrt(self.sigma_w)
        eps = torch.randn(n_samples, factor.shape[-1], dtype=self.dtype, device=self.device, generator=generator)
        return self.mu_w + eps @ factor.transpose(0, 1)

    def trajectory_from_weights(self, weights: Tensor, phase: Tensor | float, with_velocities: bool = False) -> Tensor:
        """States ``Psi(z) w`` for weights (..., n_weights) at phases (T,): (..., T, D)."""
        weights = self._tensor(weights)
        phase = self._tensor(phase).reshape(-1)
        rows = _stacked_basis(phase, self.n_basis, self.width, self.duration, with_velocities)
        w = weights.reshape(*weights.shape[:-1], self.n_dof, self.n_basis)
        out = torch.einsum("tan,...dn->...tad", rows, w)
        return out.reshape(*out.shape[:-2], -1)

    def sample(
        self,
        n_samples: int,
        phase: Tensor | float,
        with_velocities: bool = False,
        noise: bool = False,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Sample trajectories at phases (T,): (n_samples, T, D).

        Draws one weight vector per trajectory (so each sample is a smooth movement, not independent
        per-step noise); ``noise=True`` additionally adds i.i.d. ``N(0, Sigma_y)`` observation noise.
        """
        phase = self._tensor(phase).reshape(-1)
        traj = self.trajectory_from_weights(self.sample_weights(n_samples, generator), phase, with_velocities)
        if noise:
            dim = traj.shape[-1]
            factor = _matrix_sqrt(self.sigma_y[:dim, :dim])
            eps = torch.randn(traj.shape, dtype=self.dtype, device=self.device, generator=generator)
            traj = traj + eps @ factor.transpose(0, 1)
        return traj

    # ---- conditioning --------------------------------------------------------------------------------------

    def condition(
        self,
        phase: float | Tensor,
        y: Tensor,
        cov: Tensor | float = 0.0,
        with_velocities: bool | None = None,
    ) -> ProMP:
        """ProMP conditioned on via-point ``y`` at ``phase`` (Paraschos et al. 2013, Eqs. 5-6).

        ``y`` is a position (n_dof,) or position+velocity (2 n_dof,) via-point with covariance ``cov``
        (scalar, diagonal or matrix; 0 = exact). Gaussian conditioning in weight space::

            S = Psi Sigma_w Psi^T + cov,  K = Sigma_w Psi^T S^-1
            mu_w'    = mu_w + K (y - Psi mu_w)
            Sigma_w' = Sigma_w - K Psi Sigma_w

        Returns a new ProMP with the same basis, duration and ``Sigma_y``.
        """
        y = self._tensor(y)
        if y.ndim != 1:
            raise ValueError(f"via-point y must be one state vector (D,), got shape {tuple(y.shape)}")
        with_velocities = self._infer_velocities(y.shape[-1], with_velocities, "via-point y")
        dim = y.shape[-1]
        via_cov = _as_cov(cov, dim, "via-point cov", self.dtype, self.device)
        psi = self.basis_matrix(self._tensor(phase).reshape(()), with_velocities)  # (D, K)
        sig_psi_t = self.sigma_w @ psi.transpose(0, 1)  # (K, D)
        innovation_cov = psi @ sig_psi_t + via_cov
        chol = _cholesky(innovation_cov, "The via-point innovation covariance Psi Sigma_w Psi^T + cov")
        # K^T = S^-1 (Psi Sigma_w), via two triangular solves rather than an explicit inverse.
        gain_t = torch.cholesky_solve(sig_psi_t.transpose(0, 1), chol)  # (D, K)
        mu_w = self.mu_w + (y - psi @ self.mu_w) @ gain_t
        sigma_w = self.sigma_w - sig_psi_t @ gain_t
        return ProMP(mu_w, sigma_w, self.n_dof, self.n_basis, self.width, self.duration, self.sigma_y)

    # ---- persistence and devices ---------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Plain dict of tensors and python scalars; loadable with ``torch.load(..., weights_only=True)``."""
        return {
            **FORMAT.header(),
            "n_dof": self.n_dof,
            "n_basis": self.n_basis,
            "width": self.width,
            "duration": self.duration,
            "mu_w": self.mu_w.detach().clone(),
            "sigma_w": self.sigma_w.detach().clone(),
            "sigma_y": self.sigma_y.detach().clone(),
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> ProMP:
        """Inverse of :meth:`state_dict`; checks the format tag so a wrong file fails loudly."""
        FORMAT.check(state, "ProMP.from_state_dict")  # another format or version: one ValueError line
        return cls(
            state["mu_w"],
            state["sigma_w"],
            state["n_dof"],
            state["n_basis"],
            state["width"],
            state["duration"],
            state["sigma_y"],
        )

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`state_dict` to a ``.pt`` file (tensors + plain values only, no pickled classes)."""
        FORMAT.save(self.state_dict(), path)

    @classmethod
    def load(cls, path: str | os.PathLike[str], map_location: torch.device | str | None = None) -> ProMP:
        """Read a file written by :meth:`save` with ``weights_only=True`` (safe on untrusted files)."""
        return cls.from_state_dict(FORMAT.load(path, map_location=map_location))

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> ProMP:
        """Copy with parameters on ``device`` and/or in floating ``dtype``; all later outputs follow them."""

        def move(t: Tensor) -> Tensor:
            return t.to(device=device if device is not None else t.device, dtype=dtype or t.dtype)

        return ProMP(
            move(self.mu_w),
            move(self.sigma_w),
            self.n_dof,
            self.n_basis,
            self.width,
            self.duration,
            move(self.sigma_y),
        )
