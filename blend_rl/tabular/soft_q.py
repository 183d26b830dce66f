"""Tabular soft Q-learning for many independent learners at once (model-free).

Each learner ``l`` owns a Q-table, a visit counter and one environment of a :class:`VecTabularEnv`; it sees only
sampled transitions ``(s, a, reward terms, s', terminated, truncated)`` and never the model. Per step:

* act by Boltzmann exploration at temperature ``explore_temperature`` (default ``alpha``):
  ``a ~ softmax(Q(s, .) / T)``, drawn by the Gumbel-max trick;
* soft Bellman target ``y = r + gamma (1 - terminated) V(s')``, ``V = alpha logsumexp(Q / alpha)`` -- truncation is
  *not* termination, so a time-limited step still bootstraps from ``V(s')``;
* ``Q(s, a) += lr (y - Q(s, a))`` with a learning-rate schedule.

With ``cumulants`` (the sub-reward split), each learner also learns one table per sub-reward and one for its entropy
term, off-policy on the same transitions: expected-SARSA evaluation of its current Boltzmann policy
``pi = softmax(Q / alpha)``, ``Psi_j(s, a) += lr (c_j + gamma (1 - terminated) sum_a' pi(a'|s') Psi_j(s', a') -
Psi_j(s, a))`` and ``H(s, a) += lr (gamma (1 - terminated) sum_a' pi(a'|s') (H(s', a') - alpha log pi(a'|s')) -
H(s, a))`` (the same rate as the Q update). These are the per-sub-reward values GPI needs
(:mod:`blend_rl.tabular.policy_eval` computes them exactly for a model).

The learning-rate schedule matters with noisy transitions: a constant rate keeps the Q-table jittering around the
fixed point (a quick check with 10 % noise and a constant rate reached neither 95 % nor 99 % of the optimal return
in 150k steps), while the per-pair ``visit`` schedule ``lr / n(s, a) ** lr_power`` averages the noise out
(Even-Dar & Mansour 2003 give convergence for powers in (0.5, 1]).

Written in numpy: see :class:`blend_rl.envs.tabular.VecTabularEnv` for why.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from blend_rl.envs.tabular import VecTabularEnv
from blend_rl.shaping.potentials import RewardSpecNumpy
from blend_rl.shaping.values import log_policy, soft_value

LR_SCHEDULES = ("constant", "linear", "visit")


class TabularSoftQ:
    """``L`` soft Q-learners with their own tables and visit counts.

    Args:
        q0: ``(L, S, A)`` initial tables (copied).
        alpha: entropy temperature of the soft Bellman target.
        gamma: discount.
        lr, lr_schedule, lr_power, lr_min: learning rate ``lr`` under ``constant``; decayed linearly to ``lr_min``
            over ``total_steps`` under ``linear``; ``max(lr_min, lr / n(s, a) ** lr_power)`` under ``visit``.
        explore_temperature: Boltzmann temperature of the behaviour policy (``None``: ``alpha``).
        cumulants: ``(L, C, T)`` reward-term weights of the ``C`` cumulants each learner evaluates its policy on
            (None: no evaluation tables).
    """

    def __init__(
        self,
        q0: np.ndarray,
        alpha: float,
        gamma: float,
        lr: float = 1.0,
        lr_schedule: str = "visit",
        lr_power: float = 0.7,
        lr_min: float = 0.0,
        total_steps: int = 1,
        explore_temperature: float | None = None,
        cumulants: np.ndarray | None = None,
    ):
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
        self.cumulants = None if cumulants is None else np.asarray(cumulants, dtype=np.float64)
        L, S, A = self.q.shape
        # (L, S, A, C + 1): Psi_j for every cumulant, then the entropy table H (see the module docstring)
        self._evals = None if cumulants is None else np.zeros((L, S, A, self.cumulants.shape[1] + 1))

    @property
    def evals(self) -> np.ndarray | None:
        """``(L, C + 1, S, A)`` the evaluation tables (None without cumulants)."""
        return None if self._evals is None else np.ascontiguousarray(self._evals.transpose(0, 3, 1, 2))

    @property
    def n_learners(self) -> int:
        return self.q.shape[0]

    def act(self, states: np.ndarray, gumbel: np.ndarray) -> np.ndarray:
        """Boltzmann actions for ``states`` (one per learner), given standard Gumbel noise ``(L, A)``."""
        return np.argmax(self.q[self._rows, states] / self.temperature + gumbel, axis=-1)

    def soft_value(self, states: np.ndarray) -> np.ndarray:
        q = self.q[self._rows, states]
        return soft_value(q, self.alpha)

    def _rate(self, n: np.ndarray) -> np.ndarray | float:
        if self.lr_schedule == "constant":
            return self.lr
        if self.lr_schedule == "linear":
            frac = min(self.steps / self.total_steps, 1.0)
            return self.lr + frac * (self.lr_min - self.lr)
        return np.maximum(self.lr_min, self.lr / n**self.lr_power)

    def update(self, s, a, r, s_next, terminated, terms=None) -> np.ndarray:
        """One update per learner; returns the TD errors ``(L,)``. ``terms`` ``(L, T)`` feed the evaluation tables."""
        target = r + self.gamma * (~terminated) * self.soft_value(s_next)
        idx = (self._rows, s, a)
        self.counts[idx] += 1
        td = target - self.q[idx]
        rate = self._rate(self.counts[idx])
        self.q[idx] += rate * td
        if self._evals is not None:
            self._update_evals(idx, terms, s_next, terminated, rate)
        self.steps += 1
        return td

    def _update_evals(self, idx, terms, s_next, terminated, rate) -> None:
        logp = log_policy(self.q[self._rows, s_next], self.alpha)  # (L, A)
        pi = np.exp(logp)
        ev_next = self._evals[self._rows, s_next]  # (L, A, C + 1)
        cont = self.gamma * (~terminated)
        c = np.einsum("lct,lt->lc", self.cumulants, terms)  # (L, C)
        y = np.empty((len(s_next), c.shape[1] + 1))
        y[:, :-1] = c + cont[:, None] * np.einsum("la,lac->lc", pi, ev_next[:, :, :-1])
        y[:, -1] = cont * (pi * (ev_next[:, :, -1] - self.alpha * logp)).sum(-1)
        cur = self._evals[idx]  # (L, C + 1)
        self._evals[idx] = cur + np.reshape(rate, (-1, 1)) * (y - cur)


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
            r = spec.on_samples(s, a, terms, s_next, terminated, done_steps + i)
            learner.update(s, a, r, s_next, terminated, terms)
            t = done_steps + i + 1
            if on_eval is not None and (t % eval_every == 0 or t == steps):
                on_eval(t, learner.q)
        done_steps += n
        if on_progress is not None:
            on_progress(n)
