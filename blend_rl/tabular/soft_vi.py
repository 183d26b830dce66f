"""Soft value iteration: exact, vectorised over all states and over many learners at once.

``Q_{k+1}(s, a) = sum_{s'} P(s' | s, a) [R(s, a, s') + gamma (1 - done) V_k(s')]``,
``V_k(s) = alpha log sum_a exp(Q_k(s, a) / alpha)`` (thesis Eqs. 2.6-2.7). With ``alpha = 0`` it is ordinary value
iteration.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from blend_rl.envs.tabular import TabularModel
from blend_rl.shaping.values import soft_value


def soft_bellman_backup(model: TabularModel, reward: Tensor, q: Tensor, alpha: float, gamma: float) -> Tensor:
    """One soft Bellman backup of ``q`` (``(L, S, A)``) under per-learner rewards ``reward`` (``(L, S, A, K)``)."""
    v = soft_value(q, alpha)  # (L, S)
    v_next = v[:, model.next_state]  # (L, S, A, K)
    not_done = (~model.terminated).to(q.dtype)
    return (model.prob * (reward + gamma * not_done * v_next)).sum(-1)


def soft_value_iteration(
    model: TabularModel,
    reward: Tensor,
    alpha: float,
    gamma: float,
    iterations: int | None = None,
    tol: float = 1e-10,
    max_iterations: int = 100_000,
    q0: Tensor | None = None,
    callback: Callable[[int, Tensor], None] | None = None,
    reward_at: Callable[[int], Tensor] | None = None,
) -> tuple[Tensor, int]:
    """Run soft VI for ``L`` rewards at once.

    Args:
        reward: ``(L, S, A, K)`` or ``(S, A, K)`` reward on the model's outcomes.
        iterations: run exactly this many backups; ``None`` runs to convergence (sup-norm change below ``tol``).
        q0: ``(L, S, A)`` initial tables (default zeros).
        callback: called as ``callback(k, q_k)`` for ``k = 0`` (the initial tables) and after every backup.
        reward_at: ``k -> reward`` for backup ``k`` (a reward that changes over the iterations, e.g. a fading
            potential); ``reward`` is used where it is None.

    Returns:
        ``(q, k)``: the final tables and the number of backups done.
    """
    single = reward.dim() == 3
    if single:
        reward = reward[None]
    L = reward.shape[0]
    q = (
        torch.zeros(L, model.n_states, model.n_actions, dtype=reward.dtype, device=reward.device)
        if q0 is None
        else q0.clone()
    )
    if callback is not None:
        callback(0, q)
    limit = iterations if iterations is not None else max_iterations
    k = 0
    while k < limit:
        q_new = soft_bellman_backup(model, reward if reward_at is None else reward_at(k), q, alpha, gamma)
        delta = (q_new - q).abs().max().item()
        q, k = q_new, k + 1
        if callback is not None:
            callback(k, q)
        if iterations is None and delta < tol:
            break
    else:
        if iterations is None:
            raise RuntimeError(
                f"soft value iteration did not converge to {tol} in {max_iterations} iterations "
                f"(gamma={gamma}); raise algo.max_iterations or loosen algo.tol"
            )
    return (q[0] if single else q), k
