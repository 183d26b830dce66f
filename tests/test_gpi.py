"""True GPI (tabular): every sub-policy evaluated on every sub-reward, acting on max_i Q^{pi_i}_r."""

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from blend_rl.envs.tabular import TabularModel, VecTabularEnv
from blend_rl.envs.taxi import SubRewards, build_taxi_model
from blend_rl.shaping.potentials import plain_spec, zero_shot_q
from blend_rl.tabular.evaluation import greedy, optimal_return, policy_return
from blend_rl.tabular.policy_eval import evaluate_subpolicies, soft_policy_evaluation, task_values
from blend_rl.tabular.soft_q import TabularSoftQ, train_soft_q
from blend_rl.tabular.soft_vi import soft_value_iteration

ALPHA, GAMMA = 0.1, 0.99


def _exact(rainy):
    model = build_taxi_model(rainy)
    split = SubRewards(OmegaConf.to_container(OmegaConf.load("conf/env/taxi.yaml").subrewards), model)
    w = torch.tensor(split.weight_matrix(model.term_names), dtype=torch.float64)
    q, _ = soft_value_iteration(model, torch.einsum("sakt,lt->lsak", model.term_stack(), w), ALPHA, GAMMA, tol=1e-11)
    return model, w, q, evaluate_subpolicies(model, q, w, ALPHA, GAMMA)


@pytest.fixture(scope="module", params=[1.0, 0.9], ids=["deterministic", "noisy"])
def taxi(request):
    return _exact(request.param)


def _brute_force_soft_q(model, log_pi, reward, iterations=3000):
    """Max-ent evaluation by plain iteration: Q <- E[r + gamma (1 - done) sum_a' pi (Q - alpha log pi)](s')."""
    pi = log_pi.exp()
    q = torch.zeros_like(log_pi)
    not_done = (~model.terminated).to(q.dtype)
    for _ in range(iterations):
        v = (pi * (q - ALPHA * log_pi)).sum(-1)
        q = (model.prob * (reward + GAMMA * not_done * v[model.next_state])).sum(-1)
    return q


def test_own_reward_evaluation_is_the_soft_q(taxi):
    model, w, q, evals = taxi
    for i in range(q.shape[0]):  # Psi_ii + H_i is the sub-policy's own soft Q (entropy counted once)
        torch.testing.assert_close(evals[i, i] + evals[i, -1], q[i], atol=1e-6, rtol=0)


def test_gpi_equals_max_of_brute_force_task_evaluations(taxi):
    model, w, q, evals = taxi
    full = model.reward()
    brute = torch.stack([_brute_force_soft_q(model, torch.log_softmax(qi / ALPHA, -1), full) for qi in q])
    torch.testing.assert_close(task_values(evals), brute, atol=1e-6, rtol=0)
    torch.testing.assert_close(zero_shot_q("gpi", q, evals=evals), brute.max(0).values, atol=1e-6, rtol=0)


def test_gpi_guarantee(taxi):
    """Soft GPI (Hunt et al. 2019): the Boltzmann policy of max_i Q^{pi_i}_r is at least as good, to 1e-6."""
    model, w, q, evals = taxi
    gpi = zero_shot_q("gpi", q, evals=evals)
    log_pi = torch.log_softmax(gpi / ALPHA, -1)
    ev = soft_policy_evaluation(model, log_pi, model.reward()[None], ALPHA, GAMMA)
    q_gpi = ev[0] + ev[1]
    assert (q_gpi - gpi).min().item() >= -1e-6
    assert (q_gpi - gpi).max().item() > 1e-3  # a real improvement somewhere, not an identity


def test_gpi_zero_shot_on_taxi(taxi):
    model, w, q, evals = taxi
    full = model.reward()
    ret = policy_return(model, full, greedy(zero_shot_q("gpi", q, evals=evals))[None]).item()
    opt = optimal_return(model, full)
    if bool((model.prob[model.prob > 0] == 1).all()):
        assert ret == pytest.approx(opt, abs=1e-9)  # deterministic: optimal
    else:
        assert ret >= opt - 0.05 * abs(opt)  # noisy: the 95 % threshold
    max_q = policy_return(model, full, greedy(zero_shot_q("max_q", q))[None]).item()
    assert max_q < ret  # the old rule (own values) is not GPI


def test_gpi_refuses_subpolicies_without_evaluations():
    q = torch.zeros(2, 3, 2, dtype=torch.float64)
    with pytest.raises(ValueError, match="evaluated on every sub-reward"):
        zero_shot_q("gpi", q)


def _chain():
    """4 states in a row, actions left/right; right from state 2 terminates with +1 (cumulant 0); a -0.1 term
    (cumulant 1) on every left move."""
    S, A = 4, 2
    nxt = torch.zeros(S, A, 1, dtype=torch.long)
    term = torch.zeros(S, A, 1, dtype=torch.bool)
    goal, cost = torch.zeros(S, A, 1, dtype=torch.float64), torch.zeros(S, A, 1, dtype=torch.float64)
    for s in range(S):
        nxt[s, 0, 0] = max(s - 1, 0)
        cost[s, 0, 0] = -0.1
        nxt[s, 1, 0] = min(s + 1, S - 1)
    goal[2, 1, 0], term[2, 1, 0] = 1.0, True
    start = torch.tensor([0.5, 0.5, 0.0, 0.0], dtype=torch.float64)
    return TabularModel(nxt, torch.ones(S, A, 1, dtype=torch.float64), {"goal": goal, "cost": cost}, term, start, 20)


def test_learned_evaluation_tables_converge_to_the_exact_evaluation():
    """Tabular soft Q's off-policy per-sub-reward tables match exact soft policy evaluation of its policy."""
    model = _chain()
    w = torch.eye(2, dtype=torch.float64)
    spec = plain_spec(torch.tensor([[1.0, 1.0]], dtype=torch.float64), 4, 2, 0.9)
    learner = TabularSoftQ(
        np.zeros((1, 4, 2)),
        0.5,
        0.9,
        lr=1.0,
        lr_schedule="visit",
        lr_power=0.6,
        total_steps=1,
        cumulants=w.numpy()[None],
    )
    rng = np.random.default_rng(0)
    env = VecTabularEnv(model, 1, [np.random.default_rng(1)])
    train_soft_q(learner, env, spec.numpy(), 60_000, [rng], eval_every=10**9)
    q = torch.from_numpy(learner.q)
    exact = evaluate_subpolicies(model, q, w, 0.5, 0.9)[0]
    learned = torch.from_numpy(learner.evals[0])
    seen = slice(0, 3)  # state 3 lies past the terminating step: never visited, its tables stay at 0
    assert (learned[:, seen] - exact[:, seen]).abs().max().item() < 0.05
    assert (learned[:, seen]).abs().max().item() > 0.5  # not trivially zero
    torch.testing.assert_close(learned[0] + learned[1] + learned[2], q[0], atol=0.05, rtol=0)


def test_gpi_init_starts_the_table_at_the_gpi_values(taxi):
    """Tabular gpi_init: the learner's initial table is max_i Q^{pi_i}_r (what gpi acts on); its reward is r."""
    from blend_rl.shaping.potentials import composite_specs

    model, w, q, evals = taxi
    ones = torch.ones(len(model.term_names), dtype=torch.float64)
    spec, q0 = composite_specs(["none", "gpi_init"], ones, q, None, ALPHA, GAMMA, evals=evals)
    torch.testing.assert_close(q0[1], zero_shot_q("gpi", q, evals=evals), atol=0, rtol=0)
    assert not q0[0].any() and torch.equal(spec.weights[0], spec.weights[1]) and not spec.phi.any()
    with pytest.raises(ValueError, match=r"^shaping=gpi_init needs every sub-policy evaluated on every sub-reward"):
        composite_specs(["gpi_init"], ones, q, None, ALPHA, GAMMA)


@pytest.mark.slow
def test_gpi_init_taxi_blend_run_is_optimal_from_its_first_evaluation(tmp_path):
    """experiment=taxi_blend with soft VI: gpi_init's greedy policy is optimal at iteration 0 on deterministic Taxi
    (exact sub-policies: GPI is zero-shot optimal there) and stays so."""
    from conftest import compose_config

    from blend_rl.experiments.taxi_blend import run_taxi_blend

    cfg = compose_config(["experiment=taxi_blend", "algo=soft_vi", "shaping.modes=[none,gpi_init]", "progress=false"])
    metrics = run_taxi_blend(cfg, tmp_path / "run")
    rows = [r.split(",") for r in (tmp_path / "run" / "curves.csv").read_text().splitlines()[1:]]
    gpi_init = [float(r[2]) for r in rows if r[0] == "gpi_init"]
    none = [float(r[2]) for r in rows if r[0] == "none"]
    assert gpi_init[0] == pytest.approx(metrics["optimal_return"], abs=1e-9) and none[0] < gpi_init[0]
    assert min(gpi_init) == pytest.approx(metrics["optimal_return"], abs=1e-9)
