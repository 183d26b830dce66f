"""The Taxi env with wall penalty: reward split, wall detection, exact model vs the gymnasium env."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.envs.toy_text.taxi import MAP

from blend_rl.envs.tabular import VecTabularEnv
from blend_rl.envs.taxi import TAXI_TERMS, SubRewards, decode_state, encode_state, make_taxi_env


def blocked(row: int, col: int, action: int) -> bool:
    """Independent wall check read straight off the printed map (not the env's code)."""
    if action == 0:
        return row == 4
    if action == 1:
        return row == 0
    line = MAP[row + 1]
    if action == 2:
        return col == 4 or line[2 * col + 2] == "|"
    if action == 3:
        return col == 0 or line[2 * col] == "|"
    return False


@pytest.mark.parametrize("model_name", ["taxi_model", "noisy_taxi_model"])
def test_terms_sum_to_full_reward_and_taxi_reward(model_name, request):
    model = request.getfixturevalue(model_name)
    assert model.term_names == list(TAXI_TERMS)
    full = model.reward()
    total = sum(model.terms[t] for t in TAXI_TERMS)
    assert torch.equal(full, total)
    # move + dropoff + illegal is Taxi-v4's own reward: only -1, +20 or -10 on every real outcome
    native = (model.terms["move"] + model.terms["dropoff"] + model.terms["illegal"])[model.prob > 0]
    assert set(native.unique().tolist()) <= {-1.0, 20.0, -10.0}


@pytest.mark.parametrize("model_name", ["taxi_model", "noisy_taxi_model"])
def test_thesis_split_sums_to_reward_everywhere(model_name, request, thesis_split):
    model = request.getfixturevalue(model_name)
    split = SubRewards(thesis_split, model)
    total = sum(split.reward(model, n) for n in split.names)
    assert torch.allclose(total, model.reward(), atol=0)


def test_wall_penalty_fires_exactly_on_blocked_moves(taxi_model):
    wall = taxi_model.terms["wall"][..., 0]
    for s in range(taxi_model.n_states):
        row, col, _, _ = decode_state(s)
        for a in range(6):
            assert (wall[s, a] == -100.0) == blocked(row, col, a), (row, col, a)


def test_noisy_wall_penalty_on_lateral_slips(noisy_taxi_model):
    m = noisy_taxi_model
    # A sideways slip into a wall leaves the taxi in place too: every move outcome that stays is penalised.
    for s in range(0, m.n_states, 7):
        for a in range(4):
            for k in range(m.prob.shape[-1]):
                if m.prob[s, a, k] == 0:
                    continue
                stayed = int(m.next_state[s, a, k]) == s
                assert (m.terms["wall"][s, a, k] == -100.0) == stayed
    # probabilities: intended 0.9, each side 0.05, rows sum to one
    assert torch.allclose(m.prob.sum(-1), torch.ones(m.n_states, m.n_actions, dtype=m.prob.dtype))
    s = encode_state(2, 2, 0, 1)
    assert sorted(m.prob[s, 0].tolist()) == pytest.approx([0.05, 0.05, 0.9])


def test_subrewards_must_sum_to_reward(taxi_model):
    with pytest.raises(ValueError, match="do not sum to the env reward.*illegal"):
        SubRewards({"walls": {"wall": 1.0}, "task": {"move": 1.0, "dropoff": 1.0}}, taxi_model)
    with pytest.raises(ValueError, match="unknown reward term.*'crash'"):
        SubRewards({"walls": {"crash": 1.0}}, taxi_model)
    with pytest.raises(ValueError, match="empty"):
        SubRewards({}, taxi_model)
    # any number of groups, any weights that add up per term, is fine
    SubRewards({"a": {"wall": 0.5}, "b": {"wall": 0.5, "move": 1.0}, "c": {"dropoff": 1.0, "illegal": 1.0}}, taxi_model)


def test_gym_wrapper_matches_model(taxi_model):
    env = make_taxi_env(rainy_probability=1.0)
    rng = np.random.default_rng(0)
    s, _ = env.reset(seed=0)
    for _ in range(3000):
        a = int(rng.integers(6))
        s2, r, term, trunc, info = env.step(a)
        assert int(taxi_model.next_state[s, a, 0]) == s2
        assert bool(taxi_model.terminated[s, a, 0]) == term
        for name, value in info["reward_terms"].items():
            assert taxi_model.terms[name][s, a, 0].item() == value
        assert r == pytest.approx(sum(info["reward_terms"].values()))
        s = s2
        if term or trunc:
            s, _ = env.reset()
    assert gym.make("blend_rl/TaxiWalls-v0").reset(seed=1)[0] in range(500)


def test_vectorised_simulator_matches_noisy_model(noisy_taxi_model):
    m = noisy_taxi_model
    s = encode_state(2, 2, 0, 1)  # open cell: all three outcomes distinct
    n = 20000
    env = VecTabularEnv(m, 1, np.random.default_rng(0))
    outcomes = []
    for _ in range(n):
        env.state = np.array([s])
        _, s_next, terms, _, _ = env.step(np.zeros(1, dtype=np.int64))
        outcomes.append(s_next[0])
    s_next = np.array(outcomes)
    counts = {int(k): c / n for k, c in zip(*np.unique(s_next, return_counts=True))}
    expected = {int(m.next_state[s, 0, k]): float(m.prob[s, 0, k]) for k in range(3)}
    assert counts.keys() == expected.keys()
    for k, p in expected.items():
        assert abs(counts[k] - p) < 0.01
    assert terms.shape == (1, len(m.term_names))


def test_simulator_truncates_at_time_limit(taxi_model):
    env = VecTabularEnv(taxi_model, 4, np.random.default_rng(0))
    pickup = np.full(4, 4)  # pick-up attempts never terminate
    for t in range(taxi_model.time_limit):
        s, s_next, _, terminated, truncated = env.step(pickup)
        assert not terminated.any()
        assert truncated.all() == (t == taxi_model.time_limit - 1)
    assert (env.elapsed == 0).all()
