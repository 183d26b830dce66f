"""Weighted and fading potentials: Phi = f(x) [sum_i beta_i V_i - (sum_i beta_i - 1) V_0]."""

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from blend_rl.envs.taxi import SubRewards, build_taxi_model
from blend_rl.shaping.potentials import (
    check_fade,
    check_weights,
    composite_specs,
    fade_scale,
    plain_spec,
    potential,
    soft_value,
)
from blend_rl.tabular.soft_vi import soft_value_iteration

ALPHA, GAMMA = 0.1, 0.95


@pytest.fixture(scope="module")
def taxi():
    model = build_taxi_model(0.9)  # noisy: the expectation over s' matters
    split = SubRewards(OmegaConf.to_container(OmegaConf.load("conf/env/taxi.yaml").subrewards), model)
    w = torch.tensor(split.weight_matrix(model.term_names), dtype=torch.float64)
    w = torch.cat([w, torch.zeros(1, w.shape[1], dtype=torch.float64)])
    q, _ = soft_value_iteration(model, torch.einsum("sakt,lt->lsak", model.term_stack(), w), ALPHA, GAMMA, tol=1e-10)
    return model, q[:-1], q[-1]


@pytest.mark.parametrize("mode", ["value", "value_corrected"])
def test_constant_weights_keep_the_optimal_policy(taxi, mode):
    model, sub_q, zero_q = taxi
    beta = torch.tensor([0.3, 1.7], dtype=torch.float64)
    ones = torch.ones(len(model.term_names), dtype=torch.float64)
    spec, _ = composite_specs([mode, "none"], ones, sub_q, zero_q, ALPHA, GAMMA, weights=beta)
    reward = spec.on_model(model.term_stack(), model.next_state, model.terminated)
    q, _ = soft_value_iteration(model, reward, ALPHA, GAMMA, tol=1e-11)
    phi = potential(mode, sub_q, ALPHA, zero_q, beta)
    assert phi.abs().max() > 1  # a real potential
    torch.testing.assert_close(q[0] + phi[:, None], q[1], atol=1e-6, rtol=0)  # Q*_shaped = Q* - Phi
    assert torch.equal(q[0].argmax(-1), q[1].argmax(-1))


def test_weighted_correction_leaves_one_entropy_bonus(taxi):
    _, sub_q, zero_q = taxi
    task_only = potential("value_corrected", sub_q, ALPHA, zero_q, torch.tensor([0.0, 1.0], dtype=torch.float64))
    torch.testing.assert_close(task_only, soft_value(sub_q[1], ALPHA))  # sum beta = 1: no offset
    ones = potential("value_corrected", sub_q, ALPHA, zero_q)
    torch.testing.assert_close(ones, soft_value(sub_q, ALPHA).sum(0) - soft_value(zero_q, ALPHA))


def test_fade_scales_the_potential_to_zero(taxi):
    model, sub_q, zero_q = taxi
    ones = torch.ones(len(model.term_names), dtype=torch.float64)
    spec, _ = composite_specs(["value_corrected", "none"], ones, sub_q, zero_q, ALPHA, GAMMA, scale_fade=(10, 30))
    args = (model.term_stack(), model.next_state, model.terminated)
    plain = plain_spec(ones[None], model.n_states, model.n_actions, GAMMA).on_model(*args)[0]
    full = composite_specs(["value_corrected"], ones, sub_q, zero_q, ALPHA, GAMMA)[0].on_model(*args)[0]
    torch.testing.assert_close(spec.on_model(*args, x=10)[0], full)
    torch.testing.assert_close(spec.on_model(*args, x=20)[0], 0.5 * (full + plain))
    torch.testing.assert_close(spec.on_model(*args, x=30)[0], plain)
    torch.testing.assert_close(spec.on_model(*args, x=30)[1], plain)  # the unfaded learner is untouched
    assert np.allclose(fade_scale(np.array([[0.0, 0.0], [np.inf, np.inf]]), 5), [0.0, 1.0])
    # the sampled-transition form fades the same way
    num = spec.numpy()
    s, a = np.array([3, 3]), np.array([1, 1])
    sn, terms = np.array([103, 103]), np.zeros((2, len(model.term_names)))
    d0 = num.on_samples(s, a, terms, sn, np.array([False, False]), x=0)
    d20 = num.on_samples(s, a, terms, sn, np.array([False, False]), x=20)
    assert d0[0] != 0 and d20[0] == pytest.approx(0.5 * d0[0]) and d0[1] == d20[1] == 0


def test_bad_weights_and_fades_are_refused():
    with pytest.raises(ValueError, match="2 sub-policies"):
        check_weights([1.0, 2.0, 3.0], 2)
    with pytest.raises(ValueError, match="one number per sub-policy"):
        check_weights(["a", 1], 2)
    with pytest.raises(ValueError, match="start <= end"):
        check_fade([30, 10])
    assert check_weights(None, 2) is None and check_fade(None) is None
