"""Fitting ProMP weights from demonstrations (thesis Eqs. 2.13 and 2.14): demonstrations checked and phase-normalised,
then one ridge regression per demonstration (:func:`fit_weights`); :meth:`blend_rl.promp.ProMP.fit` adds the
Gaussian over them."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

from blend_rl.promp.basis import _check_basis, default_width, rbf_basis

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
