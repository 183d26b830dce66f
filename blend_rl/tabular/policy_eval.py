"""Soft policy evaluation of a sub-policy on every sub-reward: the successor-feature values that GPI needs.

For a stochastic policy ``pi`` (here: a sub-policy's Boltzmann policy ``softmax(Q_i / alpha)``) and cumulants
``c_j(s, a, s')`` (the sub-rewards), the evaluation returns, per cumulant,

``Psi_j(s, a) = E[c_j + gamma (1 - done) sum_a' pi(a'|s') Psi_j(s', a')]`` (plain, no entropy term),

and one more table for the entropy term, attributed to no sub-reward:

``H(s, a) = gamma E[(1 - done) sum_a' pi(a'|s') (H(s', a') - alpha log pi(a'|s'))]``.

The max-ent value of ``pi`` on a reward ``r = sum_j w_j c_j`` is then ``Q^pi_r = sum_j w_j Psi_j + H``: the entropy
bonus counted once, whatever the weights. For the sub-policy's own reward this is its soft Q at convergence (a
test checks it). Evaluation is infinite-horizon and discounted, bootstrapped through the time limit, like soft value
iteration; it is solved exactly as a linear system over states, ``V = (I - gamma P_pi)^{-1} r_pi``.
"""

from __future__ import annotations

import torch
from torch import Tensor

from blend_rl.envs.tabular import TabularModel
from blend_rl.shaping.values import log_policy


def _policy_matrices(model: TabularModel, pi: Tensor) -> Tensor:
    """``(S, S)`` discount-free continuation matrix ``P_pi(s, s') = sum_a pi(a|s) P(s', not done | s, a)``."""
    S = model.n_states
    cont = model.prob * (~model.terminated).to(model.prob.dtype)  # (S, A, K)
    w = pi[:, :, None] * cont  # (S, A, K)
    P = torch.zeros(S, S, dtype=model.prob.dtype, device=model.prob.device)
    rows = torch.arange(S, device=pi.device)[:, None, None].expand_as(model.next_state)
    P.index_put_((rows.reshape(-1), model.next_state.reshape(-1)), w.reshape(-1), accumulate=True)
    return P


def soft_policy_evaluation(
    model: TabularModel, log_pi: Tensor, cumulants: Tensor, alpha: float, gamma: float
) -> Tensor:
    """Exact evaluation of the policy ``exp(log_pi)`` (``(S, A)``) on ``cumulants`` (``(C, S, A, K)``).

    Returns:
        ``(C + 1, S, A)``: ``Psi_j`` for every cumulant, then the entropy table ``H`` (see the module docstring).
    """
    pi = log_pi.exp()
    P = _policy_matrices(model, pi)
    S = model.n_states
    cont = model.prob * (~model.terminated).to(model.prob.dtype)  # (S, A, K)
    r_sa = (model.prob[None] * cumulants).sum(-1)  # (C, S, A): expected immediate cumulant
    r_pi = (pi[None] * r_sa).sum(-1)  # (C, S)
    ent = -alpha * (pi * log_pi).sum(-1)  # (S,): entropy bonus of the state's action choice
    # Psi_j: V_j = r_pi + gamma P V_j; H: V_H(s) = ent(s) + gamma P V_H (the bonus is paid at every visited state)
    rhs = torch.cat([r_pi, ent[None]]).T  # (S, C + 1)
    A_mat = torch.eye(S, dtype=P.dtype, device=P.device) - gamma * P
    v = torch.linalg.solve(A_mat, rhs).T  # (C + 1, S)
    v_next = v[:, model.next_state]  # (C + 1, S, A, K)
    q = gamma * (cont[None] * v_next).sum(-1)  # (C + 1, S, A)
    q[:-1] += r_sa
    return q


def evaluate_subpolicies(
    model: TabularModel, sub_q: Tensor, cumulant_weights: Tensor, alpha: float, gamma: float
) -> Tensor:
    """``(n, C + 1, S, A)``: each sub-policy (Boltzmann of ``sub_q[i]``) evaluated on every cumulant.

    ``cumulant_weights`` is ``(C, T)``: cumulant ``j`` is ``w_j . terms`` (the sub-reward split's weight matrix).
    """
    terms = model.term_stack()  # (S, A, K, T)
    cum = torch.einsum("sakt,ct->csak", terms, cumulant_weights.to(terms.dtype))
    return torch.stack([soft_policy_evaluation(model, log_policy(q, alpha), cum, alpha, gamma) for q in sub_q])


def task_values(evals: Tensor, weights: Tensor | None = None) -> Tensor:
    """``(n, S, A)`` max-ent values ``Q^{pi_i}_r = sum_j w_j Psi_ij + H_i`` of every sub-policy on ``r``.

    ``evals`` is ``(n, C + 1, S, A)`` (:func:`evaluate_subpolicies`); ``weights`` ``(C,)`` default all ones (the task
    reward is the sum of the sub-rewards).
    """
    C = evals.shape[1] - 1
    w = torch.ones(C, dtype=evals.dtype) if weights is None else weights.to(evals.dtype)
    return torch.einsum("ncsa,c->nsa", evals[:, :-1], w) + evals[:, -1]


def gpi_q(evals: Tensor, weights: Tensor | None = None) -> Tensor:
    """``(S, A)`` the GPI table ``max_i Q^{pi_i}_r`` (act greedily on it, or Boltzmann at alpha: soft GPI)."""
    return task_values(evals, weights).max(0).values
