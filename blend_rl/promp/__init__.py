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

Modules: :mod:`~blend_rl.promp.basis` (the normalised RBF basis and ``Psi``), :mod:`~blend_rl.promp.gaussian`
(Cholesky, Gaussian log-density, covariance helpers), :mod:`~blend_rl.promp.fit` (ridge fit of the weights,
Eqs. 2.13-2.14), :mod:`~blend_rl.promp.model` (:class:`ProMP`: marginals, log-density, sampling, conditioning,
save / load). Every public name is importable from ``blend_rl.promp``.
"""

from __future__ import annotations

from blend_rl.promp.basis import basis_matrix, default_width, rbf_basis
from blend_rl.promp.fit import fit_weights
from blend_rl.promp.gaussian import mvn_log_prob
from blend_rl.promp.model import ProMP

__all__ = [
    "ProMP",
    "basis_matrix",
    "default_width",
    "fit_weights",
    "mvn_log_prob",
    "rbf_basis",
]
