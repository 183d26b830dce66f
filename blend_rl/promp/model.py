"""The :class:`ProMP`: a Gaussian over basis weights, with its marginals (Eq. 2.12), log-density, sampling,
conditioning on via-points, and save / load (conventions in :mod:`blend_rl.promp`)."""

from __future__ import annotations

import math
import os
from typing import Any

import torch
from torch import Tensor

from blend_rl.promp.basis import _check_basis, _stacked_basis, basis_matrix, default_width
from blend_rl.promp.fit import _check_finite, _prepare_demos, _ridge_weights
from blend_rl.promp.gaussian import _as_cov, _cholesky, _matrix_sqrt, mvn_log_prob
from blend_rl.versioned import FileFormat

__all__ = ["ProMP"]

FORMAT = FileFormat(
    "blend_rl.promp.ProMP",
    1,
    what="saved ProMP",
    fix="fit it again (ProMP.fit) and save it with ProMP.save",
)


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
