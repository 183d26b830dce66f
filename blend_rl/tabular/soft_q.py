"""Tabular soft Q-learning for many independent learners at once (model-free).

Each learner ``l`` owns a Q-table, a visit counter and one environment of a :class:`VecTabularEnv`; it sees only
sampled transitions ``(s, a, reward terms, s', terminated, truncated)`` and never the model. Per step:

* act by Boltzmann exploration at temperature ``explore_temperature`` (default ``alpha``):
  ``a ~ softmax(Q(s, .) / T)``, drawn by the Gumbel-max trick;
* soft Bellman target ``y = r + gamma (1 - terminated) V(s')``, ``V = alpha logsumexp(Q / alpha)`` -- truncation is
  *not* termination, so a time-limited step still bootstraps from ``V(s')``;
* ``Q(s, a) += lr (y - Q(s, a))`` with a learning-rate schedule.

The learning-rate schedule matters with noisy transitions: a constant rate keeps the Q-table jittering around the
fixed point (a quick check with 10 % noise and a constant rate reached neither 95 % nor 99 % of the optimal return
in 150k steps), while the per-pair ``visit`` schedule ``lr / n(s, a) ** lr_power`` averages the noise out
(Even-Dar & Mansour 2003 give convergence for powers in (0.5, 1]).

Written in numpy: see :class:`blend_rl.envs.tabular.VecTabularEnv` for why.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from blend_rl.envs.tabular import VecTabularEnv
from blend_rl.shaping.potentials import RewardSpecNumpy

LR_SCHEDULES = ("constant", "linear", "visit")


def _logsumexp(x: np.ndarray) -> np.ndarray:
    m = x.max(-1)
    return m + np.log(np.exp(x - m[..., None]).sum(-1))


class TabularSoftQ:
    """``L`` soft Q-learners with their own tables and visit counts.

    Args:
        q0: ``(L, S, A)`` initial tables (copied).
        alpha: entropy temperature of the soft Bellman target.
        gamma: discount.
        lr, lr_schedule, lr_power, lr_min: learning rate ``lr`` under ``constant``; decayed linearly to ``lr_min``
            over ``total_steps`` under ``linear``; ``max(lr_min, lr / n(s, a) ** lr_power)`` under ``visit``.
        explore_temperature: Boltzmann temperature of the behaviour policy (``None``: ``alpha``).
    """

    def __init__(self, q0: np.ndarray, alpha: float, gamma: float, lr: float = 1.0, lr_schedule: str = "visit",
                 lr_power: float = 0.7, lr_min: float = 0.0, total_steps: int = 1,
                 explore_temperature: float | None = None):
        if lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"unknown lr_schedule {lr_schedule!r}; choose one of {list(LR_SCHEDULES)}")
        if alpha <= 0:
            raise ValueError(f"tabular soft Q-learning needs alpha > 0 (got {alpha})")
        self.q = np.array(q0, dtype=np.float64, copy=True)
        self.counts = np.zeros(self.q.shape, dtype=np.int64)
        self.alpha, self.gamma = float(alpha), float(gamma)
        self.lr, self.lr_schedule, self.lr_power, self.lr_min = float(lr), lr_schedule, float(lr_power), float(lr_min)
        self.total_steps = max(int(total_steps), 1)
        self.temperature = float(alpha if explore_temperature is None else explore_temperature)
        self.steps = 0
        self._rows = np.arange(self.q.shape[0])

    @property
    def n_learners(self) -> int:
        return self.q.shape[0]

    def act(self, states: np.ndarray, gumbel: np.ndarray) -> np.ndarray:
        """Boltzmann actions for ``states`` (one per learner), given standard Gumbel noise ``(L, A)``."""
        return np.argmax(self.q[self._rows, states] / self.temperature + gumbel, axis=-1)

    def soft_value(self, states: np.ndarray) -> np.ndarray:
        q = self.q[self._rows, states]
        return self.alpha * _logsumexp(q / self.alpha)

    def _rate(self, n: np.ndarray) -> np.ndarray | float:
        if self.lr_schedule == "constant":
            return self.lr
        if self.lr_schedule == "linear":
            frac = min(self.steps / self.total_steps, 1.0)
            return self.lr + frac * (self.lr_min - self.lr)
        return np.maximum(self.lr_min, self.lr / n ** self.lr_power)

    def update(self, s, a, r, s_next, terminated) -> np.ndarray:
        """One update per learner; returns the TD errors ``(L,)``."""
        target = r + self.gamma * (~terminated) * self.soft_value(s_next)
        idx = (self._rows, s, a)
        self.counts[idx] += 1
        td = target - self.q[idx]
        self.q[idx] += self._rate(self.counts[idx]) * td
        self.steps += 1
        return td


def train_soft_q(
    learner: TabularSoftQ,
    env: VecTabularEnv,
    spec: RewardSpecNumpy,
    steps: int,
    rngs,
    eval_every: int,
    on_eval: Callable[[int, np.ndarray], None] | None = None,
    on_progress: Callable[[int], None] | None = None,
    chunk: int = 4096,
    streams=None,
) -> None:
    """Train ``learner`` for ``steps`` env steps per learner on rewards ``spec``.

    ``rngs`` (a generator or a list of them) drive exploration; learner ``l`` draws from ``rngs[streams[l]]``, so
    learners on one stream explore with the same noise and a learner's draws never depend on its batch-mates (see
    :class:`VecTabularEnv`). ``on_eval(step, q)`` is called at step 0 and every ``eval_every`` steps (and at the end);
    ``on_progress(n)`` after every chunk of ``n`` steps. Exploration noise is drawn ``chunk`` steps at a time: one
    large draw is far cheaper than thousands of tiny ones.
    """
    if env.n_envs != learner.n_learners:
        raise ValueError(f"{env.n_envs} envs for {learner.n_learners} learners: need one env per learner")
    rngs = list(rngs) if isinstance(rngs, (list, tuple)) else [rngs]
    L, _, A = learner.q.shape
    streams = np.zeros(L, dtype=np.int64) if streams is None else np.asarray(streams, dtype=np.int64)
    if on_eval is not None:
        on_eval(0, learner.q)
    done_steps = 0
    while done_steps < steps:
        n = min(chunk, steps - done_steps)
        gumbel = np.stack([g.gumbel(size=(n, A)) for g in rngs])[streams].transpose(1, 0, 2)  # (n, L, A)
        for i in range(n):
            s = env.state
            a = learner.act(s, gumbel[i])
            s, s_next, terms, terminated, _ = env.step(a)
            r = spec.on_samples(s, a, terms, s_next, terminated)
            learner.update(s, a, r, s_next, terminated)
            t = done_steps + i + 1
            if on_eval is not None and (t % eval_every == 0 or t == steps):
                on_eval(t, learner.q)
        done_steps += n
        if on_progress is not None:
            on_progress(n)
