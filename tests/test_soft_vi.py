"""Soft value iteration, exact evaluation, and the policy invariance of every shaping mode under exact solutions."""

import pytest
import torch

from blend_rl.curves import steps_to, threshold
from blend_rl.envs.taxi import SubRewards
from blend_rl.shaping.potentials import composite_specs, log_policy, potential, soft_value
from blend_rl.tabular.evaluation import greedy, optimal_return, policy_return
from blend_rl.tabular.soft_vi import soft_bellman_backup, soft_value_iteration

ALPHA, GAMMA = 0.1, 0.99


def solve_subpolicies(model, split_spec, tol=1e-12):
    split = SubRewards(split_spec, model)
    rewards = torch.stack([split.reward(model, n) for n in split.names] + [torch.zeros_like(model.reward())])
    q, _ = soft_value_iteration(model, rewards, ALPHA, GAMMA, tol=tol)
    return q[:-1], q[-1]


def test_soft_bellman_equation_holds(taxi_model):
    q, k = soft_value_iteration(taxi_model, taxi_model.reward(), ALPHA, GAMMA, tol=1e-11)
    residual = soft_bellman_backup(taxi_model, taxi_model.reward()[None], q[None], ALPHA, GAMMA)[0] - q
    assert residual.abs().max() < 1e-9
    assert k > 10  # it really iterated


def test_soft_value_and_log_policy_are_stable_at_low_temperature():
    q = torch.tensor([[0.0, -50.0, -1000.0]], dtype=torch.float64)
    lp = log_policy(q, 0.01)
    assert torch.isfinite(lp).all()  # log(softmax) would give -inf here
    assert lp[0, 2].item() == pytest.approx(-100000.0)
    assert soft_value(q, 0.0).item() == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("model_name", ["taxi_model", "noisy_taxi_model"])
def test_shaping_keeps_the_optimal_soft_policy(model_name, request, thesis_split):
    model = request.getfixturevalue(model_name)
    sub_q, zero_q = solve_subpolicies(model, thesis_split)
    modes = ["none", "value", "value_corrected", "log_policy", "q_init"]
    spec, q0 = composite_specs(modes, torch.ones(4, dtype=torch.float64), sub_q, zero_q, ALPHA, GAMMA)
    rewards = spec.on_model(model.term_stack(), model.next_state, model.terminated)
    q, _ = soft_value_iteration(model, rewards, ALPHA, GAMMA, tol=1e-12, q0=q0)
    pi = torch.softmax(q / ALPHA, dim=-1)
    for i, mode in enumerate(modes[1:], start=1):
        assert (pi[i] - pi[0]).abs().max() < 1e-6, mode
    # potential modes: Q*_shaped = Q* - Phi exactly (thesis appendix A)
    for i, mode in ((1, "value"), (2, "value_corrected")):
        phi = potential(mode, sub_q, ALPHA, zero_q)
        assert (q[i] - (q[0] - phi[:, None])).abs().max() < 1e-7


def test_log_policy_reward_equals_value_shaping_when_deterministic(taxi_model, thesis_split):
    sub_q, zero_q = solve_subpolicies(taxi_model, thesis_split)
    spec, _ = composite_specs(["value", "log_policy"], torch.ones(4, dtype=torch.float64), sub_q, zero_q, ALPHA, GAMMA)
    r = spec.on_model(taxi_model.term_stack(), taxi_model.next_state, taxi_model.terminated)[..., 0]
    assert (r[0] - r[1]).abs().max() < 1e-8


def test_shaped_potential_is_zero_at_terminal_states(taxi_model, thesis_split):
    sub_q, zero_q = solve_subpolicies(taxi_model, thesis_split, tol=1e-9)
    spec, _ = composite_specs(["value"], torch.ones(4, dtype=torch.float64), sub_q, zero_q, ALPHA, GAMMA)
    r = spec.on_model(taxi_model.term_stack(), taxi_model.next_state, taxi_model.terminated)[0]
    phi = potential("value", sub_q, ALPHA)
    done = taxi_model.terminated
    s_idx = torch.arange(taxi_model.n_states)[:, None, None].expand_as(done)
    # on a terminal transition the shaped reward is r - Phi(s): nothing is bootstrapped from s'
    expected = taxi_model.reward()[done] - phi[s_idx[done]]
    assert torch.allclose(r[done], expected)


def test_exact_evaluation(taxi_model):
    full = taxi_model.reward()
    # always "drop off" with an empty taxi: -10 on each of the 200 steps
    drop = torch.full((1, taxi_model.n_states), 5)
    assert policy_return(taxi_model, full, drop).item() == pytest.approx(-2000.0)
    q, _ = soft_value_iteration(taxi_model, full, 0.0, 1.0, iterations=300)
    opt = optimal_return(taxi_model, full)
    assert policy_return(taxi_model, full, greedy(q)[None]).item() == pytest.approx(opt)
    assert 7.0 < opt < 9.0  # Taxi's well-known optimum: about 7.9 per episode


def test_reproduces_issue_iteration_counts(taxi_model, thesis_split):
    """Deterministic Taxi, gamma 0.99, alpha 0.1: iterations until the greedy policy is within 1 % of optimal."""
    sub_q, zero_q = solve_subpolicies(taxi_model, thesis_split, tol=1e-9)
    modes = ["none", "value", "value_corrected"]
    spec, q0 = composite_specs(modes, torch.ones(4, dtype=torch.float64), sub_q, zero_q, ALPHA, GAMMA)
    rewards = spec.on_model(taxi_model.term_stack(), taxi_model.next_state, taxi_model.terminated)
    full = taxi_model.reward()
    curve = []
    soft_value_iteration(
        taxi_model,
        rewards,
        ALPHA,
        GAMMA,
        iterations=30,
        q0=q0,
        callback=lambda k, q: curve.append(policy_return(taxi_model, full, greedy(q))),
    )
    curve = torch.stack(curve)
    target = threshold(optimal_return(taxi_model, full), 0.99)
    got = {m: steps_to(range(31), curve[:, i].numpy(), target) for i, m in enumerate(modes)}
    assert got == {"none": 14, "value": 16, "value_corrected": 1}
