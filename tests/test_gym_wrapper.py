"""PotentialShaping (a gymnasium.Wrapper): the same potential-based reward as ValueShaping, for any gym learner."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from blend_rl.shaping import DiscreteSoftQValue, PotentialShaping, ValueShaping

GAMMA, ALPHA = 0.9, 0.5


class Walk(gym.Env):
    """A 1-D walk on [0, 4]: action 0 left, 1 right; reaching 4 terminates; 6 steps truncate."""

    observation_space = gym.spaces.Box(0.0, 4.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 1.0, 0
        return np.array([self.x], np.float32), {}

    def step(self, action):
        self.x = float(np.clip(self.x + (1.0 if action == 1 else -1.0), 0.0, 4.0))
        self.t += 1
        return np.array([self.x], np.float32), -1.0, self.x == 4.0, self.t >= 6, {}


def q_fn(scale):
    return lambda obs: torch.stack([scale * obs[..., 0], scale * obs[..., 0] ** 2 / 4], dim=-1)


VALUES = [DiscreteSoftQValue(q_fn(1.0), ALPHA), DiscreteSoftQValue(q_fn(-0.5), ALPHA)]
ZERO = DiscreteSoftQValue(q_fn(0.1), ALPHA)


def phi(x, weights=(1.0, 1.0), zero=False):
    obs = torch.tensor([x], dtype=torch.float32)
    out = sum(w * float(v.value(obs)) for w, v in zip(weights, VALUES))
    return out - (sum(weights) - 1) * float(ZERO.value(obs)) if zero else out


def test_shaped_reward_is_r_plus_gamma_phi_next_minus_phi_and_zero_at_terminal():
    env = PotentialShaping(Walk(), VALUES, gamma=GAMMA)
    env.reset(seed=0)
    x = 1.0
    for _ in range(3):  # right, right, right: 2, 3, 4 (terminal)
        obs, r, terminated, truncated, info = env.step(1)
        x_next = float(obs[0])
        expected_next = 0.0 if terminated else phi(x_next)
        assert r == pytest.approx(-1.0 + GAMMA * expected_next - phi(x), abs=1e-6)
        assert info["reward_raw"] == -1.0 and info["shaping_phi"] == pytest.approx(phi(x), abs=1e-6)
        x = x_next
    assert terminated and not truncated


def test_truncation_keeps_the_potential_and_the_sum_telescopes():
    env = PotentialShaping(Walk(), VALUES, gamma=GAMMA, weights=[0.5, 2.0], zero_value=ZERO)
    env.reset(seed=0)
    shaped = raw = 0.0
    for t, a in enumerate([0, 0, 1, 0, 0, 0]):  # never terminal: truncated at step 6
        obs, r, terminated, truncated, info = env.step(a)
        shaped += GAMMA**t * r
        raw += GAMMA**t * info["reward_raw"]
    assert truncated and not terminated
    # sum_t gamma^t (r_t + gamma Phi_{t+1} - Phi_t) = sum_t gamma^t r_t + gamma^T Phi(s_T) - Phi(s_0)
    w = (0.5, 2.0)
    assert shaped == pytest.approx(raw + GAMMA**6 * phi(float(obs[0]), w, True) - phi(1.0, w, True), abs=1e-5)


def test_same_numbers_as_value_shaping():
    transform = ValueShaping(VALUES, gamma=GAMMA, mode="value")
    env = PotentialShaping(Walk(), VALUES, gamma=GAMMA)
    obs, _ = env.reset(seed=0)
    for a in [1, 0, 1, 1, 1]:
        next_obs, r, terminated, _, info = env.step(a)
        expected, _ = transform.shape(
            torch.tensor(obs),
            torch.tensor([a]),
            torch.tensor(next_obs),
            torch.tensor([info["reward_raw"]]),
            torch.tensor([terminated]),
        )
        assert r == pytest.approx(float(expected), abs=1e-6)
        obs = next_obs
        if terminated:
            break


def test_refuses_bad_arguments():
    with pytest.raises(ValueError, match="at least one"):
        PotentialShaping(Walk(), [], gamma=GAMMA)
    with pytest.raises(ValueError, match="2 weights for 1"):
        PotentialShaping(Walk(), VALUES[:1], gamma=GAMMA, weights=[1.0, 1.0])
    with pytest.raises(ValueError, match="outside"):
        PotentialShaping(Walk(), VALUES, gamma=1.5)
