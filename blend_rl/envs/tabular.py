"""Exact tabular models: transition and reward-term tensors, and a vectorised simulator built on them.

A :class:`TabularModel` stores every (state, action) pair's possible outcomes in a fixed-width "outcome" layout
(``K`` outcomes per pair, zero-probability padding where a pair has fewer). This keeps the model dense and
vectorisable (soft value iteration and exact policy evaluation are a handful of gathers) while staying far smaller
than a dense ``S x A x S`` matrix; :meth:`TabularModel.dense_transitions` builds the dense one when needed.

Reward *terms* are stored separately, one tensor per named term, so that sub-rewards can be any weighted grouping
of them (see :class:`blend_rl.envs.taxi.SubRewards`).

:class:`VecTabularEnv` samples from a model for many independent environments at once. Model-free learners
(:mod:`blend_rl.tabular.soft_q`) interact only through it and never read the model themselves.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


@dataclass
class TabularModel:
    """Exact model of a finite MDP with reward terms.

    Attributes:
        next_state: ``(S, A, K)`` int64, the state reached by outcome ``k``.
        prob: ``(S, A, K)`` float64, its probability (rows sum to 1; padding has probability 0).
        terms: reward term name -> ``(S, A, K)`` float64 value of that term on that outcome.
        terminated: ``(S, A, K)`` bool, whether the outcome ends the episode (a true terminal, not a time limit).
        start: ``(S,)`` float64 start-state distribution.
        time_limit: episode step limit (truncation: bootstrapped by learners, never treated as terminal).
    """

    next_state: Tensor
    prob: Tensor
    terms: dict[str, Tensor]
    terminated: Tensor
    start: Tensor
    time_limit: int

    @property
    def n_states(self) -> int:
        return self.next_state.shape[0]

    @property
    def n_actions(self) -> int:
        return self.next_state.shape[1]

    @property
    def term_names(self) -> list[str]:
        return list(self.terms)

    def reward(self, weights: Mapping[str, float] | None = None) -> Tensor:
        """``(S, A, K)`` reward: the weighted sum of terms (all terms with weight 1 when ``weights`` is None)."""
        if weights is None:
            weights = {name: 1.0 for name in self.terms}
        unknown = sorted(set(weights) - set(self.terms))
        if unknown:
            raise KeyError(f"unknown reward term(s) {unknown}; this model's terms are {self.term_names}")
        out = torch.zeros_like(self.prob)
        for name, w in weights.items():
            out = out + float(w) * self.terms[name]
        return out

    def term_stack(self) -> Tensor:
        """``(S, A, K, T)`` all reward terms stacked in :attr:`term_names` order."""
        return torch.stack([self.terms[n] for n in self.term_names], dim=-1)

    def dense_transitions(self) -> Tensor:
        """``(S, A, S)`` dense transition matrix P(s' | s, a)."""
        S, A, _ = self.next_state.shape
        P = torch.zeros(S, A, S, dtype=self.prob.dtype, device=self.prob.device)
        P.scatter_add_(2, self.next_state, self.prob)
        return P

    def to(self, device: str | torch.device) -> TabularModel:
        return TabularModel(
            next_state=self.next_state.to(device),
            prob=self.prob.to(device),
            terms={k: v.to(device) for k, v in self.terms.items()},
            terminated=self.terminated.to(device),
            start=self.start.to(device),
            time_limit=self.time_limit,
        )

    def signature(self) -> dict:
        """A small description used to check that saved tables belong to a compatible model."""
        return {
            "n_states": self.n_states,
            "n_actions": self.n_actions,
            "terms": self.term_names,
            "time_limit": self.time_limit,
        }


class VecTabularEnv:
    """Steps ``n_envs`` independent copies of a :class:`TabularModel` at once, with auto-reset.

    Observations are state indices. ``step`` returns the per-term rewards ``(n_envs, T)`` so that each learner can
    weight them into its own (sub-)reward. Episodes are truncated after ``model.time_limit`` steps; the returned
    ``next_state`` is always the true successor (a learner needs it to bootstrap through truncation), while
    :attr:`state` already holds the reset state for the next step.

    Randomness comes from ``rngs`` (one generator per *stream*); env ``i`` draws from ``rngs[streams[i]]``. Envs on the
    same stream see the same uniform draws (common random numbers: modes compared under one seed face the same
    luck), and an env's draws do not depend on which other envs share the batch, so a learner's curve is the same
    whether it runs alone or beside others.

    Implemented with numpy rather than torch on purpose: with a few dozen environments every operation is tiny, and
    torch's per-operation overhead measured ~3x numpy's here (50 us vs 15 us for the same four-op update).
    """

    def __init__(self, model: TabularModel, n_envs: int, rngs, streams=None, block: int = 4096):
        self.n_envs = n_envs
        self.rngs = list(rngs) if isinstance(rngs, (list, tuple)) else [rngs]
        self.streams = np.zeros(n_envs, dtype=np.int64) if streams is None else np.asarray(streams, dtype=np.int64)
        if self.streams.shape != (n_envs,) or self.streams.max() >= len(self.rngs):
            raise ValueError(f"streams must give one of {len(self.rngs)} generators for each of {n_envs} envs")
        self._next = model.next_state.cpu().numpy()
        cum = torch.cumsum(model.prob, dim=-1).cpu().numpy()
        cum[..., -1] = 1.0 + 1e-12  # guard against round-off so a uniform draw always lands in some outcome
        self._cum = cum
        self._terms = model.term_stack().cpu().numpy()
        self._terminated = model.terminated.cpu().numpy()
        self._start_cum = np.cumsum(model.start.cpu().numpy())
        self._start_cum[-1] = 1.0 + 1e-12
        self.time_limit = model.time_limit
        self._block = block
        self._i = block  # forces a refill on the first step
        self.elapsed = np.zeros(n_envs, dtype=np.int64)
        first = np.array([g.random() for g in self.rngs])[self.streams]
        self.state = np.searchsorted(self._start_cum, first, side="right")

    def _refill(self) -> None:
        # One draw per stream per block: (block, n_envs) uniforms for the outcome and for a possible reset.
        draws = np.stack([g.random((2, self._block)) for g in self.rngs])  # (G, 2, block)
        self._u_step = draws[self.streams, 0].T
        self._u_reset = draws[self.streams, 1].T
        self._i = 0

    def step(self, actions: np.ndarray):
        """Advance every env by one step.

        Returns:
            ``(state, next_state, terms, terminated, truncated)``: the state acted in, its successor, ``(n, T)``
            reward terms, and the termination / time-limit flags of the transition.
        """
        if self._i >= self._block:
            self._refill()
        u, u_reset = self._u_step[self._i], self._u_reset[self._i]
        self._i += 1
        s = self.state
        k = (u[:, None] >= self._cum[s, actions]).sum(-1)
        s_next = self._next[s, actions, k]
        terms = self._terms[s, actions, k]
        terminated = self._terminated[s, actions, k]
        self.elapsed += 1
        truncated = (self.elapsed >= self.time_limit) & ~terminated
        done = terminated | truncated
        new_state = s_next
        if done.any():
            new_state = s_next.copy()
            new_state[done] = np.searchsorted(self._start_cum, u_reset[done], side="right")
            self.elapsed[done] = 0
        self.state = new_state
        return s, s_next, terms, terminated, truncated
