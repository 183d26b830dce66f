"""Playing a drum performance: :func:`play_episode` (any action rule: a learned policy, replayed targets) and
:func:`play_targets` (joint targets of a trajectory), both returning a :class:`Performance`.

Imports nothing of the trajectory optimiser (:mod:`blend_rl.drum.trajopt`): playing a learned policy stays light.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from blend_rl.envs.drumkit.hits import Hit
from blend_rl.envs.drumkit.score import Score

if TYPE_CHECKING:  # annotations only: playing imports nothing of the optimiser
    from blend_rl.drum.trajopt.setup import DrumSetup


# ------------------------------------------------------------------------------------------------ playing


@dataclass
class Performance:
    """What one play of a trajectory produced (times in score time)."""

    hits: list[Hit]
    reward_terms: dict[str, float]  # env reward terms summed over the episode
    episode_return: float
    clipped_steps: int  # control steps whose target change exceeded env.max_delta (then clipped)
    qpos: np.ndarray  # (n, dof) joint positions after each control step


def play_episode(
    env,
    score: Score,
    act: Callable[[int, np.ndarray], tuple[np.ndarray, bool]],
    on_step: Callable[[int, Any], None] | None = None,
    expected_steps: int | None = None,
) -> Performance:
    """Reset ``env`` on ``score`` and play it to the time limit: ``act(k, obs) -> (action, flagged)`` chooses each
    action (``flagged`` steps are counted in ``clipped_steps``); ``on_step(k, env)`` is called after the reset
    (``k = -1``) and after every control step. With ``expected_steps`` an episode of another length is refused."""
    obs, _ = env.reset(options={"score": score})
    n = env.episode_steps
    if expected_steps is not None and n != expected_steps:
        raise RuntimeError(f"env episode has {n} steps, expected {expected_steps}")
    if on_step is not None:
        on_step(-1, env)
    sums = dict.fromkeys(("promp", "vaj", "hit", "wrong"), 0.0)
    total, flagged = 0.0, 0
    qpos = np.empty((n, env.dof))
    for k in range(n):
        a, flag = act(k, obs)
        flagged += int(flag)
        obs, reward, _, truncated, info = env.step(a)
        total += reward
        for key, v in info["reward_terms"].items():
            sums[key] = sums.get(key, 0.0) + float(v)
        qpos[k] = env.data.qpos[: env.dof]
        if on_step is not None:
            on_step(k, env)
        if truncated:
            qpos = qpos[: k + 1]
            break
    if expected_steps is not None and len(qpos) != expected_steps:
        raise RuntimeError("env truncated the episode early")
    return Performance(list(env.hits), sums, float(total), flagged, qpos)


def play_targets(
    setup: DrumSetup,
    score: Score,
    targets: np.ndarray,
    on_step: Callable[[int, Any], None] | None = None,
) -> Performance:
    """Play ``targets`` (n, dof) in the setup's env on ``score``; ``on_step(k, env)`` is called after reset
    (``k = -1``) and after every control step."""
    env = setup.env
    n = setup.n_steps(score)
    targets = np.asarray(targets, dtype=np.float64)
    if targets.shape != (n, setup.dof):
        raise ValueError(
            f"targets have shape {targets.shape}, but this score needs ({n}, {setup.dof}) at "
            f"{1 / setup.dt:g} Hz, count-in {setup.count_in_s:g} s, tail {setup.tail_s:g} s"
        )
    prev = setup.ready.copy()
    max_delta = env.max_delta

    def act(k: int, _obs: np.ndarray) -> tuple[np.ndarray, bool]:
        nonlocal prev
        a = (targets[k] - prev) / max_delta
        clipped = bool(np.any(np.abs(a) > 1.0 + 1e-9))
        a = np.clip(a, -1.0, 1.0)
        prev = np.clip(prev + a * max_delta, setup.q_lo, setup.q_hi)
        return a, clipped

    return play_episode(env, score, act, on_step, expected_steps=n)
