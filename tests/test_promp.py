"""Tests for blend_rl.promp: basis, fit (Eqs. 2.13-2.14), marginals (Eq. 2.12), log-density, conditioning.

The cross-check against ``movement_primitives`` (test-only dependency ``movement-primitives==0.9.1``) pins
our numbers to an independent implementation; everything else checks the maths directly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from movement_primitives.promp import ProMP as RefProMP

from blend_rl.promp import ProMP, basis_matrix, default_width, fit_weights, mvn_log_prob, rbf_basis

F64 = torch.float64


def _random_promp(n_dof: int = 2, n_basis: int = 6, seed: int = 0, sigma_y: float = 1e-3) -> ProMP:
    """A ProMP with a random, well-conditioned weight distribution (no fitting involved)."""
    g = torch.Generator().manual_seed(seed)
    k = n_dof * n_basis
    mu = torch.randn(k, generator=g, dtype=F64)
    a = torch.randn(k, k, generator=g, dtype=F64) / math.sqrt(k)
    sigma = 0.1 * a @ a.T + 0.01 * torch.eye(k, dtype=F64)
    return ProMP(mu, sigma, n_dof, n_basis, duration=2.0, sigma_y=sigma_y)


def _smooth_demos(n_demos: int, n_dof: int, seed: int, lengths=None):
    """Smooth, varied position trajectories (sums of sines) with per-demo times of different durations."""
    rng = np.random.default_rng(seed)
    demos, times = [], []
    for i in range(n_demos):
        n_steps = 101 if lengths is None else lengths[i]
        dur = rng.uniform(0.5, 2.0)
        t = np.linspace(0.0, dur, n_steps)
        z = t / dur
        amp = rng.normal(size=(2, n_dof))
        freq = rng.uniform(0.5, 1.5, size=(2, n_dof))
        y = amp[0] * np.sin(2 * np.pi * freq[0] * z[:, None]) + amp[1] * np.cos(np.pi * freq[1] * z[:, None])
        demos.append(y)
        times.append(t)
    return demos, times


# ---- basis -------------------------------------------------------------------------------------------------


def test_basis_is_normalised_and_derivative_matches_finite_differences():
    z = torch.linspace(-0.2, 1.2, 57, dtype=F64)
    phi, dphi = rbf_basis(z, 8, default_width(8))
    assert phi.shape == dphi.shape == (57, 8)
    torch.testing.assert_close(phi.sum(-1), torch.ones(57, dtype=F64), rtol=0, atol=1e-12)
    # Derivative of a partition of unity sums to zero, and equals the central difference of phi.
    torch.testing.assert_close(dphi.sum(-1), torch.zeros(57, dtype=F64), rtol=0, atol=1e-10)
    eps = 1e-6
    fd = (rbf_basis(z + eps, 8, default_width(8))[0] - rbf_basis(z - eps, 8, default_width(8))[0]) / (2 * eps)
    torch.testing.assert_close(dphi, fd, rtol=1e-6, atol=1e-6)
    # Thesis definition, written out: b_i = exp(-(z - c_i)^2 / (2h)), phi_i = b_i / sum_j b_j.
    h = default_width(8)
    b = torch.exp(-((z[:, None] - torch.linspace(0, 1, 8, dtype=F64)) ** 2) / (2 * h))
    torch.testing.assert_close(phi, b / b.sum(-1, keepdim=True), rtol=1e-12, atol=1e-14)
    # default_width: neighbouring bases cross at 0.7 of their peak half-way between centres.
    assert math.isclose(math.exp(-((1 / 7 / 2) ** 2) / (2 * h)), 0.7, rel_tol=1e-12)


def test_basis_matrix_layout_positions_then_velocities():
    n_dof, n_basis, duration = 3, 5, 2.5
    z = torch.tensor([0.1, 0.6], dtype=F64)
    psi = basis_matrix(z, n_dof, n_basis, 0.02, duration)
    assert psi.shape == (2, 2 * n_dof, n_dof * n_basis)
    phi, dphi = rbf_basis(z, n_basis, 0.02)
    for d in range(n_dof):
        block = slice(d * n_basis, (d + 1) * n_basis)
        torch.testing.assert_close(psi[:, d, block], phi)
        torch.testing.assert_close(psi[:, n_dof + d, block], dphi / duration)  # dz/dt = 1 / duration
        off = torch.ones(n_dof * n_basis, dtype=torch.bool)
        off[block] = False
        assert torch.all(psi[:, d, off] == 0) and torch.all(psi[:, n_dof + d, off] == 0)
    assert basis_matrix(z, n_dof, n_basis, 0.02, with_velocities=False).shape == (2, n_dof, n_dof * n_basis)


# ---- fitting -----------------------------------------------------------------------------------------------


def test_fit_recovers_known_weight_distribution_from_samples():
    n_dof, n_basis, n_demos = 2, 5, 3000
    k = n_dof * n_basis
    g = torch.Generator().manual_seed(1)
    mu_true = torch.randn(k, generator=g, dtype=F64)
    a = torch.randn(k, k, generator=g, dtype=F64)
    sigma_true = 0.05 * a @ a.T / k + 0.02 * torch.eye(k, dtype=F64)
    truth = ProMP(mu_true, sigma_true, n_dof, n_basis)
    w = truth.sample_weights(n_demos, generator=g)

    # Demos of different lengths and durations, so phase normalisation is exercised too.
    lengths = [20 + (i % 4) * 10 for i in range(n_demos)]
    durations = [1.0 + 0.5 * (i % 3) for i in range(n_demos)]
    demos, times = [None] * n_demos, [None] * n_demos
    for n_steps in set(lengths):  # one batched call per length keeps the test fast
        idx = [i for i in range(n_demos) if lengths[i] == n_steps]
        traj = truth.trajectory_from_weights(w[idx], torch.linspace(0.0, 1.0, n_steps, dtype=F64))
        for j, i in enumerate(idx):
            demos[i] = traj[j]
            times[i] = torch.linspace(0.0, durations[i], n_steps, dtype=F64)

    w_fit = fit_weights(demos, times=times, n_basis=n_basis, width=truth.width)
    # Noise-free data in the span of the basis: Eq. 2.13 gives back each weight vector.
    torch.testing.assert_close(w_fit, w, rtol=0, atol=1e-6)

    fitted = ProMP.fit(demos, times=times, n_basis=n_basis, width=truth.width, cov_reg=0.0)
    assert math.isclose(fitted.duration, sum(durations) / n_demos)
    # Eq. 2.14 is the 1/N sample mean and covariance of the per-demo weights ...
    centred = w_fit - w_fit.mean(0)
    torch.testing.assert_close(fitted.mu_w, w_fit.mean(0))
    torch.testing.assert_close(fitted.sigma_w, centred.T @ centred / n_demos)
    # ... so it matches the generating Gaussian within sampling error: 5 standard errors per entry,
    # with se(mean_i) = sqrt(S_ii / N) and se(S_ij) = sqrt((S_ij^2 + S_ii S_jj) / N) for Gaussian data.
    var = torch.diagonal(sigma_true)
    assert torch.all((fitted.mu_w - mu_true).abs() < 5 * torch.sqrt(var / n_demos))
    se_cov = torch.sqrt((sigma_true**2 + var[:, None] * var[None, :]) / n_demos)
    assert torch.all((fitted.sigma_w - sigma_true).abs() < 5 * se_cov)


def test_fit_cov_reg_and_sigma_y_are_applied():
    demos, times = _smooth_demos(4, 2, seed=3)
    bare = ProMP.fit(demos, times=times, n_basis=6, cov_reg=0.0)
    reg = ProMP.fit(demos, times=times, n_basis=6, cov_reg=1e-3, sigma_y=[1.0, 2.0, 3.0, 4.0])
    torch.testing.assert_close(reg.sigma_w - bare.sigma_w, 1e-3 * torch.eye(12, dtype=F64))
    torch.testing.assert_close(reg.sigma_y, torch.diag(torch.tensor([1.0, 2.0, 3.0, 4.0], dtype=F64)))
    z = torch.linspace(0, 1, 5, dtype=F64)
    cov_pv = reg.cov_trajectory(z, with_velocities=True)
    cov_pv_clean = reg.cov_trajectory(z, with_velocities=True, include_noise=False)
    torch.testing.assert_close(cov_pv - cov_pv_clean, reg.sigma_y.expand(5, 4, 4))
    # Uniform-phase demos (no time stamps) give velocities per unit phase: duration 1.
    assert ProMP.fit(demos, n_basis=6).duration == 1.0
    # ridge = 0 takes the minimum-norm least-squares path; on a well-posed fit it agrees with lambda = 1e-12.
    torch.testing.assert_close(
        fit_weights(demos, times=times, n_basis=6, ridge=0.0), fit_weights(demos, times=times, n_basis=6)
    )
    # Equal-length demos may come stacked as one (N, T, n_dof) array.
    torch.testing.assert_close(fit_weights(np.stack(demos), n_basis=6), fit_weights(demos, n_basis=6))


# ---- marginals and log-density -----------------------------------------------------------------------------


def test_marginal_is_eq_2_12_with_explicit_basis_matrix():
    promp = _random_promp()
    z = torch.tensor([0.0, 0.3, 0.95], dtype=F64)
    for vel in (False, True):
        psi = promp.basis_matrix(z, with_velocities=vel)
        dim = psi.shape[-2]
        mean, cov = promp.marginal(z, with_velocities=vel)
        torch.testing.assert_close(mean, psi @ promp.mu_w)
        expected_cov = psi @ promp.sigma_w @ psi.transpose(-1, -2) + promp.sigma_y[:dim, :dim]
        torch.testing.assert_close(cov, expected_cov)
        torch.testing.assert_close(promp.mean_trajectory(z, with_velocities=vel), mean)


@pytest.mark.parametrize("with_velocities", [False, True])
def test_log_prob_matches_torch_multivariate_normal_batched(with_velocities):
    promp = _random_promp(n_dof=3, n_basis=7)
    dim = 6 if with_velocities else 3
    g = torch.Generator().manual_seed(5)
    phase = torch.rand(9, generator=g, dtype=F64)
    y = torch.randn(4, 9, dim, generator=g, dtype=F64)  # (B, T, D) against phases (T,)

    mean, cov = promp.marginal(phase, with_velocities=with_velocities)
    expected = torch.distributions.MultivariateNormal(mean, covariance_matrix=cov).log_prob(y)
    got = promp.log_prob(y, phase)  # layout inferred from y's last dimension
    assert got.shape == (4, 9)
    torch.testing.assert_close(got, expected, rtol=1e-12, atol=1e-10)
    torch.testing.assert_close(promp.log_prob(y, phase, with_velocities=with_velocities), expected)
    torch.testing.assert_close(promp.distribution(phase, with_velocities).log_prob(y), expected)
    # A scalar phase broadcasts over a batch of states; mvn_log_prob is the same formula.
    torch.testing.assert_close(promp.log_prob(y[:, 0], 0.4), promp.log_prob(y[:, 0], torch.full((4,), 0.4)))
    torch.testing.assert_close(mvn_log_prob(y, mean, cov), expected, rtol=1e-12, atol=1e-10)


def test_log_prob_follows_parameter_dtype_and_keeps_input_graph():
    promp = _random_promp()
    y32 = torch.zeros(5, 2, dtype=torch.float32, requires_grad=True)
    out = promp.log_prob(y32, torch.linspace(0, 1, 5))
    assert out.dtype == F64  # computed in the parameters' dtype ...
    out.sum().backward()
    assert y32.grad is not None and y32.grad.dtype == torch.float32  # ... while gradients reach the input
    p32 = promp.to(dtype=torch.float32)
    assert p32.dtype == torch.float32 and p32.log_prob(y32, torch.linspace(0, 1, 5)).dtype == torch.float32
    with pytest.raises(ValueError, match="expected 2 .positions. or 4"):
        promp.log_prob(torch.zeros(3), 0.5)


def test_log_prob_gradcheck():
    promp = _random_promp(n_dof=2, n_basis=4)
    g = torch.Generator().manual_seed(7)
    y = torch.randn(3, 4, generator=g, dtype=F64, requires_grad=True)
    phase = torch.tensor([0.15, 0.5, 0.8], dtype=F64, requires_grad=True)
    # Gradients w.r.t. states and phases (for rewards that move along the movement) ...
    assert torch.autograd.gradcheck(lambda yy, zz: promp.log_prob(yy, zz), (y, phase))

    # ... and w.r.t. the weight distribution itself (Sigma_w = A A^T + eps I stays symmetric PD).
    mu = promp.mu_w.clone().requires_grad_(True)
    a = torch.randn(8, 8, generator=g, dtype=F64).mul(0.3).requires_grad_(True)

    def by_params(mu_w, a_):
        p = ProMP(mu_w, a_ @ a_.T + 0.01 * torch.eye(8, dtype=F64), 2, 4, sigma_y=1e-3)
        return p.log_prob(y.detach(), phase.detach())

    assert torch.autograd.gradcheck(by_params, (mu, a))


# ---- cross-check with movement_primitives ------------------------------------------------------------------


def test_matches_movement_primitives_reference():
    """Mean/covariance trajectories, weights and conditioning equal movement_primitives 0.9.1 to 1e-6.

    Its conventions, read from its source, and how we configure ours to match:
    * centres linspace(0, 1, n) and b_i = exp(-(z - c_i)^2 / (2h)), normalised per step: same as ours;
    * h = -1 / (8 n^2 ln 0.7) (spacing taken as 1/n, our default_width uses 1/(n-1)): pass it as `width`;
    * time normalised by T / max(T) and velocities as d/dz: use times in [0, 1] (duration 1);
    * weights by ridge regression with lambda = 1e-12 (`ProMP.weights`); its `imitate` is an EM fit we do not
      use: we build its weight distribution with Eq. 2.14 (1/N covariance) via `from_weight_distribution`;
    * no Sigma_y and no covariance regulariser in its marginals: sigma_y = 0 and cov_reg = 0 here.
    """
    n_dof, n_basis, n_steps = 2, 10, 101
    h = -1.0 / (8.0 * n_basis**2 * np.log(0.7))
    demos, _ = _smooth_demos(6, n_dof, seed=11)
    t = np.linspace(0.0, 1.0, n_steps)

    ref = RefProMP(n_dims=n_dof, n_weights_per_dim=n_basis)
    # .copy(): movement_primitives rescales the time array in place.
    w_ref = np.stack([ref.weights(t.copy(), y, lmbda=1e-12) for y in demos])
    mean_w = w_ref.mean(0)
    cov_w = (w_ref - mean_w).T @ (w_ref - mean_w) / len(demos)
    ref.from_weight_distribution(mean_w, cov_w)

    ours = ProMP.fit(demos, times=[t] * len(demos), n_basis=n_basis, width=h, ridge=1e-12, cov_reg=0.0)
    z = torch.as_tensor(t)
    w_ours = fit_weights(demos, times=[t] * len(demos), n_basis=n_basis, width=h)
    np.testing.assert_allclose(w_ours.numpy(), w_ref, atol=1e-6, rtol=0)

    def per_step(full_cov):  # its (D*T, D*T) joint covariance, dof-major -> our (T, D, D) per-step blocks
        c = full_cov.reshape(n_dof, n_steps, n_dof, n_steps)
        return np.einsum("dtet->tde", c)

    mean_pv, cov_pv = ours.marginal(z, with_velocities=True)
    np.testing.assert_allclose(mean_pv[:, :n_dof].numpy(), ref.mean_trajectory(t.copy()), atol=1e-6, rtol=0)
    np.testing.assert_allclose(mean_pv[:, n_dof:].numpy(), ref.mean_velocities(t.copy()), atol=1e-6, rtol=0)
    np.testing.assert_allclose(
        cov_pv[:, :n_dof, :n_dof].numpy(), per_step(ref.cov_trajectory(t.copy())), atol=1e-6, rtol=0
    )
    np.testing.assert_allclose(
        cov_pv[:, n_dof:, n_dof:].numpy(), per_step(ref.cov_velocities(t.copy())), atol=1e-6, rtol=0
    )
    np.testing.assert_allclose(
        ours.cov_trajectory(z).numpy(), per_step(ref.cov_trajectory(t.copy())), atol=1e-6, rtol=0
    )

    # Conditioning on a via-point (its Eqs. 5-6 with inv(); ours with Cholesky) gives the same distribution.
    via_y, via_cov = np.array([0.3, -0.2]), 1e-4 * np.eye(n_dof)
    ref_c = ref.condition_position(via_y, y_cov=via_cov, t=0.4, t_max=1.0)
    ours_c = ours.condition(0.4, via_y, via_cov)
    np.testing.assert_allclose(ours_c.mean_trajectory(z).numpy(), ref_c.mean_trajectory(t.copy()), atol=1e-6)
    np.testing.assert_allclose(
        ours_c.cov_trajectory(z).numpy(), per_step(ref_c.cov_trajectory(t.copy())), atol=1e-6, rtol=0
    )


# ---- conditioning and sampling -----------------------------------------------------------------------------


def test_condition_on_via_point_passes_through_it_and_shrinks_variance():
    demos, times = _smooth_demos(8, 2, seed=4)
    promp = ProMP.fit(demos, times=times, n_basis=8, cov_reg=1e-6)
    z_via, via = 0.35, torch.tensor([1.5, -0.7], dtype=F64)
    via_cov = 1e-8 * torch.eye(2, dtype=F64)
    cond = promp.condition(z_via, via, via_cov)

    mean_c, cov_c = cond.marginal(z_via)
    torch.testing.assert_close(mean_c, via, rtol=0, atol=1e-5)
    var_before = torch.diagonal(promp.cov_trajectory(z_via))
    var_after = torch.diagonal(cov_c)
    assert torch.all(var_after < 1e-3 * var_before) and torch.all(var_after <= 1e-7)
    # Far from the via-point the movement keeps (most of) its variability, and nowhere does it grow.
    z = torch.linspace(0, 1, 21, dtype=F64)
    var_b = torch.diagonal(promp.cov_trajectory(z), dim1=-2, dim2=-1)
    var_a = torch.diagonal(cond.cov_trajectory(z), dim1=-2, dim2=-1)
    assert torch.all(var_a <= var_b + 1e-12)
    # Conditioned samples pass through the via-point too.
    samples = cond.sample(200, torch.tensor([z_via], dtype=F64), generator=torch.Generator().manual_seed(0))
    assert torch.all((samples[:, 0] - via).abs() < 1e-2)
    # A position+velocity via-point is inferred from its length.
    pv = torch.tensor([1.5, -0.7, 0.0, 0.0], dtype=F64)
    cond_pv = promp.condition(z_via, pv, 1e-8)
    torch.testing.assert_close(cond_pv.mean_trajectory(z_via, with_velocities=True), pv, rtol=0, atol=1e-5)


def test_sample_statistics_match_marginals():
    promp = _random_promp(n_dof=2, n_basis=5, sigma_y=0.0)
    z = torch.linspace(0, 1, 6, dtype=F64)
    s = promp.sample(20000, z, with_velocities=True, generator=torch.Generator().manual_seed(2))
    assert s.shape == (20000, 6, 4)
    mean, cov = promp.marginal(z, with_velocities=True)
    emp_cov = torch.einsum("std,ste->tde", s - s.mean(0), s - s.mean(0)) / s.shape[0]
    scale = torch.sqrt(torch.diagonal(cov, dim1=-2, dim2=-1))
    assert torch.all((s.mean(0) - mean).abs() < 5 * scale / math.sqrt(20000))
    torch.testing.assert_close(emp_cov, cov, rtol=0.05, atol=0.05 * float(cov.abs().max()))


# ---- persistence -------------------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path):
    promp = _random_promp(n_dof=3, n_basis=4, sigma_y=0.01)
    path = tmp_path / "promp.pt"
    promp.save(path)
    raw = torch.load(path, weights_only=True)  # plain dict of tensors/values: no pickled classes
    assert isinstance(raw, dict) and set(raw) >= {"mu_w", "sigma_w", "sigma_y", "n_dof", "n_basis", "width"}
    loaded = ProMP.load(path)
    for name in ("mu_w", "sigma_w", "sigma_y"):
        torch.testing.assert_close(getattr(loaded, name), getattr(promp, name), rtol=0, atol=0)
    assert (loaded.n_dof, loaded.n_basis, loaded.width, loaded.duration) == (
        promp.n_dof,
        promp.n_basis,
        promp.width,
        promp.duration,
    )
    y, z = torch.randn(5, 6, dtype=F64), torch.linspace(0, 1, 5, dtype=F64)
    torch.testing.assert_close(loaded.log_prob(y, z), promp.log_prob(y, z), rtol=0, atol=0)
    moved = promp.to("cpu")
    assert moved.device.type == "cpu" and moved is not promp
    with pytest.raises(ValueError, match="not a saved ProMP"):
        ProMP.from_state_dict({"mu_w": promp.mu_w})


# ---- clear errors ------------------------------------------------------------------------------------------


def test_bad_demonstrations_raise_clear_errors():
    good = [np.zeros((10, 2)), np.ones((12, 2))]
    with pytest.raises(ValueError, match=r"at least 2 demonstrations .* got 1"):
        ProMP.fit(good[:1])
    with pytest.raises(ValueError, match=r"at least 2 demonstrations .* got 0"):
        ProMP.fit([])
    with pytest.raises(ValueError, match=r"demo 1 has shape \(12, 3\), expected \(T_i, 2\)"):
        ProMP.fit([good[0], np.zeros((12, 3))])
    with pytest.raises(ValueError, match=r"demo 0 has shape \(10,\), expected \(T_i, n_dof\).*y\[:, None\]"):
        ProMP.fit([np.zeros(10), np.zeros(10)])
    with pytest.raises(ValueError, match=r"demos given as one array must have shape \(N, T, n_dof\)"):
        ProMP.fit(np.zeros((10, 2)))
    bad = np.ones((12, 2))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="demo 1 positions contains 1 NaN/inf"):
        ProMP.fit([good[0], bad])
    with pytest.raises(ValueError, match=r"times\[1\] contains 1 NaN/inf"):
        ProMP.fit(good, times=[np.linspace(0, 1, 10), np.r_[np.linspace(0, 1, 11), np.inf]])
    with pytest.raises(ValueError, match=r"times\[0\] has shape \(9,\), expected \(10,\)"):
        ProMP.fit(good, times=[np.linspace(0, 1, 9), np.linspace(0, 1, 12)])
    with pytest.raises(ValueError, match=r"times\[0\] must be strictly increasing"):
        ProMP.fit(good, times=[np.zeros(10), np.linspace(0, 1, 12)])
    with pytest.raises(ValueError, match="phases.* must lie in"):
        ProMP.fit(good, phases=[np.linspace(0, 2, 10), np.linspace(0, 1, 12)])
    with pytest.raises(ValueError, match="either `times`"):
        ProMP.fit(good, times=[np.linspace(0, 1, 10)] * 2, phases=[np.linspace(0, 1, 10)] * 2)
    with pytest.raises(ValueError, match=r"sigma_y must be a scalar, a vector of length 4"):
        ProMP.fit(good, sigma_y=np.ones(3))


def test_singular_marginal_gives_actionable_error():
    # cov_reg = 0 with two identical demos: Sigma_w = 0, so the marginal has no density.
    demos, _ = _smooth_demos(1, 2, seed=9)
    promp = ProMP.fit(demos * 2, n_basis=6, cov_reg=0.0)
    with pytest.raises(ValueError, match="not positive definite.*cov_reg"):
        promp.log_prob(torch.zeros(2, dtype=F64), 0.5)
