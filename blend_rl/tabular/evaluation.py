"""Exact evaluation on a tabular model: finite-horizon returns of policies and the optimal return.

Learning curves in blend_rl are exact, not rollout estimates: the expected undiscounted episode return of a policy
over the start-state distribution under the env's time limit, by backward induction over the horizon. This removes
rollout noise from every curve, so differences between modes are differences between learners.
"""

from __future__ import annotations

import torch
from torch import Tensor

from blend_rl.envs.tabular import TabularModel


def policy_return(model: TabularModel, reward: Tensor, actions: Tensor, horizon: int | None = None) -> Tensor:
    """Expected undiscounted return of deterministic policies over ``horizon`` steps (default: the time limit).

    Args:
        model: the exact model.
        reward: ``(S, A, K)`` reward the return is measured in (usually the full env reward).
        actions: ``(L, S)`` action of each of ``L`` policies in each state.

    Returns:
        ``(L,)`` expected return from the start distribution.
    """
    horizon = model.time_limit if horizon is None else horizon
    L = actions.shape[0]
    s_idx = torch.arange(model.n_states, device=actions.device)
    # Outcomes of the chosen action: (L, S, K)
    p = model.prob[s_idx, actions]
    r = (p * reward[s_idx, actions]).sum(-1)
    ns = model.next_state[s_idx, actions]
    cont = p * (~model.terminated[s_idx, actions]).to(p.dtype)
    v = torch.zeros(L, model.n_states, dtype=p.dtype, device=p.device)
    for _ in range(horizon):
        v = r + (cont * torch.gather(v, 1, ns.reshape(L, -1)).reshape(ns.shape)).sum(-1)
    return v @ model.start


def optimal_return(model: TabularModel, reward: Tensor, horizon: int | None = None) -> float:
    """The best achievable expected return within the horizon (backward induction, non-stationary optimum).

    This is an upper bound on every stationary policy's :func:`policy_return`; for Taxi the two coincide in the
    deterministic env (every start is delivered well inside 200 steps).
    """
    horizon = model.time_limit if horizon is None else horizon
    r = (model.prob * reward).sum(-1)  # (S, A)
    cont = model.prob * (~model.terminated).to(model.prob.dtype)
    v = torch.zeros(model.n_states, dtype=model.prob.dtype, device=model.prob.device)
    for _ in range(horizon):
        v = (r + (cont * v[model.next_state]).sum(-1)).max(-1).values
    return float(v @ model.start)


def greedy(q: Tensor) -> Tensor:
    """Greedy actions ``(..., S)`` of Q-tables ``(..., S, A)`` (ties: lowest action index)."""
    return q.argmax(-1)
