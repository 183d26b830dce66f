"""Tabular soft Q-learning: truncation handling, learning-rate schedules, convergence, determinism."""

import numpy as np
import pytest
import torch

from blend_rl.envs.tabular import TabularModel, VecTabularEnv
from blend_rl.shaping.potentials import RewardSpec, plain_spec
from blend_rl.tabular.soft_q import TabularSoftQ, train_soft_q
from blend_rl.tabular.soft_vi import soft_value_iteration


def chain_model(time_limit: int, n_states: int = 3, n_actions: int = 2, seed: int = 0) -> TabularModel:
    """A small deterministic MDP without terminal states and with one reward term."""
    g = torch.Generator().manual_seed(seed)
    S, A = n_states, n_actions
    return TabularModel(
        next_state=torch.randint(0, S, (S, A, 1), generator=g),
        prob=torch.ones(S, A, 1, dtype=torch.float64),
        terms={"r": torch.rand(S, A, 1, generator=g, dtype=torch.float64)},
        terminated=torch.zeros(S, A, 1, dtype=torch.bool),
        start=torch.full((S,), 1.0 / S, dtype=torch.float64),
        time_limit=time_limit,
    )


def test_truncation_bootstraps_and_termination_does_not():
    # One state, one action, reward 1, and every single step hits the time limit.
    model = TabularModel(
        next_state=torch.zeros(1, 1, 1, dtype=torch.long),
        prob=torch.ones(1, 1, 1).double(),
        terms={"r": torch.ones(1, 1, 1).double()},
        terminated=torch.zeros(1, 1, 1).bool(),
        start=torch.ones(1).double(),
        time_limit=1,
    )
    spec = plain_spec(torch.ones(1, 1).double(), 1, 1, 0.9)
    learner = TabularSoftQ(np.zeros((1, 1, 1)), alpha=0.1, gamma=0.9, lr=1.0, lr_schedule="constant")
    rng = np.random.default_rng(0)
    train_soft_q(learner, VecTabularEnv(model, 1, rng), spec.numpy(), 500, rng, eval_every=10**9)
    # bootstrapped through truncation: Q = 1 / (1 - gamma) = 10; treating truncation as terminal would give 1
    assert learner.q[0, 0, 0] == pytest.approx(10.0, abs=1e-6)

    terminal = TabularModel(**{**model.__dict__, "terminated": torch.ones(1, 1, 1).bool()})
    learner = TabularSoftQ(np.zeros((1, 1, 1)), alpha=0.1, gamma=0.9, lr=1.0, lr_schedule="constant")
    train_soft_q(learner, VecTabularEnv(terminal, 1, rng), spec.numpy(), 50, rng, eval_every=10**9)
    assert learner.q[0, 0, 0] == pytest.approx(1.0)


def test_potential_is_bootstrapped_through_truncation_and_zero_at_termination():
    spec = RewardSpec(
        weights=torch.ones(1, 1).double(),
        phi=torch.tensor([[2.0, 5.0]]).double(),
        bonus=torch.zeros(1, 2, 1).double(),
        gamma=0.5,
    ).numpy()
    s, a, terms, s2 = np.array([0]), np.array([0]), np.array([[1.0]]), np.array([1])
    truncated_step = spec.on_samples(s, a, terms, s2, terminated=np.array([False]))
    terminal_step = spec.on_samples(s, a, terms, s2, terminated=np.array([True]))
    assert truncated_step[0] == pytest.approx(1.0 + 0.5 * 5.0 - 2.0)
    assert terminal_step[0] == pytest.approx(1.0 - 2.0)


def test_learning_rate_schedules():
    q0 = np.zeros((1, 1, 1))
    visit = TabularSoftQ(q0, 0.1, 0.9, lr=1.0, lr_schedule="visit", lr_power=0.5, lr_min=0.1)
    assert visit._rate(np.array([1, 4, 400])).tolist() == pytest.approx([1.0, 0.5, 0.1])
    linear = TabularSoftQ(q0, 0.1, 0.9, lr=1.0, lr_schedule="linear", lr_min=0.2, total_steps=10)
    linear.steps = 5
    assert linear._rate(None) == pytest.approx(0.6)
    with pytest.raises(ValueError, match="unknown lr_schedule 'cosine'.*constant"):
        TabularSoftQ(q0, 0.1, 0.9, lr_schedule="cosine")


def test_converges_to_soft_value_iteration():
    model = chain_model(time_limit=5)  # frequent resets: every state is a start state
    alpha, gamma = 1.0, 0.8  # a warm temperature keeps every action explored
    exact, _ = soft_value_iteration(model, model.reward(), alpha, gamma, tol=1e-12)
    spec = plain_spec(torch.ones(4, 1).double(), 3, 2, gamma)
    # optimistic start (values are at most (1 + alpha log 2) / (1 - gamma) ~ 8.5): every action gets tried
    learner = TabularSoftQ(np.full((4, 3, 2), 10.0), alpha, gamma, lr=1.0, lr_schedule="constant")
    env_rngs = [np.random.default_rng(i) for i in range(4)]
    act_rngs = [np.random.default_rng(10 + i) for i in range(4)]
    streams = np.arange(4)
    train_soft_q(
        learner,
        VecTabularEnv(model, 4, env_rngs, streams),
        spec.numpy(),
        5000,
        act_rngs,
        eval_every=10**9,
        streams=streams,
    )
    # deterministic transitions and lr = 1: asynchronous soft value iteration, exact at convergence
    assert np.abs(learner.q - exact.numpy()[None]).max() < 1e-6


def test_same_seed_same_learning_curve():
    model = chain_model(time_limit=10, n_states=5, n_actions=3)

    def curve(seed):
        spec = plain_spec(torch.ones(2, 1).double(), 5, 3, 0.9)
        learner = TabularSoftQ(np.zeros((2, 5, 3)), 0.5, 0.9, lr=0.5, lr_schedule="visit")
        rng = np.random.default_rng(seed)
        seen = []
        train_soft_q(
            learner,
            VecTabularEnv(model, 2, np.random.default_rng(seed + 100)),
            spec.numpy(),
            300,
            rng,
            eval_every=50,
            on_eval=lambda t, q: seen.append(q.copy()),
        )
        return np.stack(seen)

    assert np.array_equal(curve(3), curve(3))
    assert not np.array_equal(curve(3), curve(4))


def test_a_learners_curve_does_not_depend_on_its_batch_mates():
    """Per-stream draws: learner 0 alone and learner 0 beside a differently rewarded learner behave identically."""
    model = chain_model(time_limit=10, n_states=5, n_actions=3)

    def final_q(weights):
        L = weights.shape[0]
        spec = plain_spec(weights, 5, 3, 0.9)
        learner = TabularSoftQ(np.zeros((L, 5, 3)), 0.5, 0.9, lr=0.5, lr_schedule="visit")
        env = VecTabularEnv(model, L, [np.random.default_rng(7)], np.zeros(L))
        train_soft_q(learner, env, spec.numpy(), 400, [np.random.default_rng(8)], eval_every=10**9, streams=np.zeros(L))
        return learner.q[0]

    alone = final_q(torch.ones(1, 1).double())
    beside = final_q(torch.tensor([[1.0], [-3.0]]).double())
    assert np.array_equal(alone, beside)
