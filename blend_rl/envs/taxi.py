"""Taxi with a wall-collision penalty, its reward split into named terms, and its exact model.

The thesis's gridworld (Chapter 5) is gymnasium's ``Taxi-v4`` plus a penalty for driving into a wall. A move
"collides" when it leaves the taxi where it was: an interior wall or the grid's edge. With ``rainy_probability``
below 1 the taxi slips sideways (Taxi-v4 ``is_rainy``), and a slip into a wall is a collision too.

Reward terms (their sum is the full reward on every transition):

============ =============================================================================================
``move``     -1 on every step that is neither a successful drop-off nor an illegal pick-up/drop-off
``dropoff``  +20 on the successful drop-off (the episode's only true termination)
``illegal``  -10 on an illegal pick-up or drop-off
``wall``     ``wall_penalty`` (default -100) on a move that leaves the taxi where it was
============ =============================================================================================

``move + dropoff + illegal`` is Taxi-v4's own reward. Sub-rewards are weighted groups of these terms
(:class:`SubRewards`), configured in ``conf/env/*.yaml``; the thesis's split is ``walls = wall`` and
``task = move + dropoff + illegal``.
"""

from __future__ import annotations

from collections.abc import Mapping

import gymnasium as gym
import numpy as np
import torch

from blend_rl.envs.subrewards import check_split
from blend_rl.envs.tabular import TabularModel

TAXI_TERMS = ("move", "dropoff", "illegal", "wall")
TAXI_ROWS = TAXI_COLS = 5
MOVE_ACTIONS = (0, 1, 2, 3)  # south, north, east, west


def taxi_reward_terms(state: int, action: int, next_state: int, reward: float, wall_penalty: float) -> dict:
    """Split one Taxi-v4 transition's reward into :data:`TAXI_TERMS`.

    A move action never changes the passenger or destination, so ``next_state == state`` for a move means exactly
    that the taxi did not move: a collision.
    """
    collided = action in MOVE_ACTIONS and next_state == state
    return {
        "move": -1.0 if reward == -1 else 0.0,
        "dropoff": float(reward) if reward == 20 else 0.0,
        "illegal": float(reward) if reward == -10 else 0.0,
        "wall": float(wall_penalty) if collided else 0.0,
    }


class TaxiWallPenalty(gym.Wrapper):
    """Adds the wall-collision penalty to a Taxi env and reports the reward terms in ``info["reward_terms"]``.

    The returned reward is the sum of the terms. Use :func:`make_taxi_env` (or ``gym.make("blend_rl/TaxiWalls-v0")``)
    to build the whole stack.
    """

    def __init__(self, env: gym.Env, wall_penalty: float = -100.0):
        super().__init__(env)
        self.wall_penalty = float(wall_penalty)
        self._state: int | None = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._state = int(obs)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        terms = taxi_reward_terms(self._state, int(action), int(obs), reward, self.wall_penalty)
        self._state = int(obs)
        info = dict(info, reward_terms=terms)
        return obs, float(sum(terms.values())), terminated, truncated, info


def make_taxi_env(
    rainy_probability: float = 1.0, wall_penalty: float = -100.0, time_limit: int = 200, **kwargs
) -> gym.Env:
    """Gymnasium Taxi-v4 with the wall penalty; ``rainy_probability < 1`` turns on Taxi-v4's ``is_rainy`` noise."""
    if not 0.0 < rainy_probability <= 1.0:
        raise ValueError(f"rainy_probability must be in (0, 1], got {rainy_probability}")
    rainy = rainy_probability < 1.0
    env = gym.make(
        "Taxi-v4",
        is_rainy=rainy,
        rainy_probability=rainy_probability if rainy else 0.8,
        max_episode_steps=time_limit,
        **kwargs,
    )
    return TaxiWallPenalty(env, wall_penalty=wall_penalty)


gym.register(id="blend_rl/TaxiWalls-v0", entry_point=make_taxi_env)


def build_taxi_model(
    rainy_probability: float = 1.0,
    wall_penalty: float = -100.0,
    time_limit: int = 200,
    device: str | torch.device = "cpu",
) -> TabularModel:
    """The exact model of :func:`make_taxi_env`, read from Taxi-v4's own transition table ``P``."""
    env = make_taxi_env(rainy_probability, wall_penalty, time_limit)
    base = env.unwrapped
    S, A = base.observation_space.n, base.action_space.n
    K = max(len(base.P[s][a]) for s in range(S) for a in range(A))
    next_state = np.zeros((S, A, K), dtype=np.int64)
    prob = np.zeros((S, A, K))
    terminated = np.zeros((S, A, K), dtype=bool)
    terms = {name: np.zeros((S, A, K)) for name in TAXI_TERMS}
    for s in range(S):
        for a in range(A):
            for k, (p, s2, r, done) in enumerate(base.P[s][a]):
                next_state[s, a, k], prob[s, a, k], terminated[s, a, k] = s2, p, done
                for name, value in taxi_reward_terms(s, a, s2, r, wall_penalty).items():
                    terms[name][s, a, k] = value
            # Padding outcomes (probability 0) point back at s so that gathers stay in range.
            next_state[s, a, len(base.P[s][a]) :] = s
    env.close()
    t = lambda x: torch.as_tensor(x, device=device)  # noqa: E731
    return TabularModel(
        next_state=t(next_state),
        prob=t(prob),
        terms={k: t(v) for k, v in terms.items()},
        terminated=t(terminated),
        start=t(np.asarray(base.initial_state_distrib, dtype=np.float64)),
        time_limit=int(time_limit),
    )


def decode_state(state: int) -> tuple[int, int, int, int]:
    """Taxi state index -> (taxi_row, taxi_col, passenger_location, destination) (Taxi-v4's encoding)."""
    dest = state % 4
    state //= 4
    pas = state % 5
    state //= 5
    return state // 5, state % 5, pas, dest


def encode_state(row: int, col: int, passenger: int, dest: int) -> int:
    """Inverse of :func:`decode_state`."""
    return ((row * 5 + col) * 5 + passenger) * 4 + dest


class SubRewards:
    """Named sub-rewards, each a weighted group of an env's reward terms, that must sum to the full reward.

    ``spec`` maps sub-reward name -> {term name: weight}, e.g. ``{"walls": {"wall": 1}, "task": {"move": 1,
    "dropoff": 1, "illegal": 1}}``. Construction fails with a clear message when a term is unknown or when the
    groups do not add up to the full reward on every transition of the model.
    """

    def __init__(self, spec: Mapping[str, Mapping[str, float]], model: TabularModel):
        if not spec:
            raise ValueError(
                "env.subrewards is empty: define at least one sub-reward, e.g. "
                "{walls: {wall: 1.0}, task: {move: 1.0, dropoff: 1.0, illegal: 1.0}}"
            )
        self.names = list(spec)
        # the one split check (blend_rl/envs/subrewards.py); a term that is 0 on every transition may be left out
        silent = [t for t in model.term_names if not bool(model.terms[t].abs().max() > 0)]
        self.weights: dict[str, dict[str, float]] = check_split(spec, model.term_names, never_reward=silent)

    def reward(self, model: TabularModel, name: str):
        """``(S, A, K)`` reward of sub-reward ``name`` on the model."""
        return model.reward(self.weights[name])

    def weight_matrix(self, term_names: list[str]) -> np.ndarray:
        """``(n_subrewards, T)`` weights in ``term_names`` order (for weighting sampled terms)."""
        return np.array([[self.weights[n].get(t, 0.0) for t in term_names] for n in self.names])
