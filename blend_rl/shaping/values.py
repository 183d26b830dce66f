"""The soft value and the soft (Boltzmann) log-policy of a Q-function: the one home of both formulas.

For a soft Q-function ``Q(s, .)`` over discrete actions at entropy temperature ``alpha`` (soft Q-learning,
Haarnoja et al. 2017, "Reinforcement Learning with Deep Energy-Based Policies", Eqs. 3-5; thesis Eqs. 2.6-2.7):

* soft value ``V(s) = alpha log sum_a exp(Q(s, a) / alpha)`` (:func:`soft_value`); ``alpha -> 0`` gives
  ``max_a Q(s, a)``, which ``alpha == 0`` returns exactly (ordinary value iteration);
* soft log-policy ``log pi(a|s) = (Q(s, a) - V(s)) / alpha`` (:func:`log_policy`), the log of the Boltzmann policy
  ``pi = softmax(Q / alpha)`` (:func:`policy`).

Every user -- soft value iteration and tabular soft Q-learning (:mod:`blend_rl.tabular`), the potentials of the
tabular modes (:mod:`blend_rl.shaping.potentials`), the neural soft-Q loss (:mod:`blend_rl.neural.losses`), saved
policies (:mod:`blend_rl.neural.saved_policy`), GPI targets (:mod:`blend_rl.neural.gpi`) and the TorchRL transform
(:mod:`blend_rl.shaping.transform`) -- calls these functions; ``tests/test_values.py`` fails on a
``logsumexp`` / ``log_softmax`` / ``softmax`` of ``Q / alpha`` written anywhere else in the package.

The functions take a torch tensor or a numpy array (the tabular learner is written in numpy, see
:class:`blend_rl.envs.tabular.VecTabularEnv`) and return the same kind; the reduction is over ``dim`` (the action
axis, last by default). ``alpha`` is a number or, for torch, a tensor (a learnable temperature); a tensor is never
compared with 0 (that would synchronise a GPU).
"""

from __future__ import annotations

import numbers

import numpy as np
import torch

__all__ = ["log_policy", "policy", "soft_value"]


def _is_zero(alpha) -> bool:
    return isinstance(alpha, numbers.Real) and alpha == 0


def _check_positive(alpha, what: str) -> None:
    if isinstance(alpha, numbers.Real) and not alpha > 0:
        raise ValueError(
            f"{what} needs a temperature alpha > 0 (got {alpha}): the greedy policy of alpha = 0 has no "
            "log-probabilities; use a positive algo.alpha"
        )


def _np_logsumexp(x: np.ndarray, dim: int) -> np.ndarray:
    m = x.max(dim, keepdims=True)
    return (m + np.log(np.exp(x - m).sum(dim, keepdims=True))).squeeze(dim)


def soft_value(q, alpha, dim: int = -1):
    """``V = alpha * logsumexp(Q / alpha)`` over ``dim``; ``alpha == 0`` gives ``max Q`` (the ``alpha -> 0`` limit).

    Args:
        q: ``(..., A, ...)`` Q-values, a torch tensor or a numpy array.
        alpha: temperature ``>= 0`` (a number), or a positive torch tensor broadcastable to the result.
        dim: the action axis.
    """
    if isinstance(alpha, numbers.Real) and alpha < 0:
        raise ValueError(f"the soft value needs a temperature alpha >= 0 (got {alpha})")
    if isinstance(q, np.ndarray):
        if _is_zero(alpha):
            return q.max(dim)
        return alpha * _np_logsumexp(q / alpha, dim)
    if _is_zero(alpha):
        return q.amax(dim)
    return alpha * torch.logsumexp(q / alpha, dim=dim)


def log_policy(q, alpha, dim: int = -1):
    """``log pi = (Q - V) / alpha = log_softmax(Q / alpha)`` over ``dim`` (the soft-Q Boltzmann policy, in logs).

    Computed as a log-softmax, never as ``log(softmax(...))``: at low temperature the softmax underflows to exactly
    0 and its log to ``-inf``.
    """
    _check_positive(alpha, "the soft log-policy")
    if isinstance(q, np.ndarray):
        x = q / alpha
        return x - np.expand_dims(_np_logsumexp(x, dim), dim)
    return torch.log_softmax(q / alpha, dim=dim)


def policy(q, alpha, dim: int = -1):
    """The Boltzmann policy ``pi = softmax(Q / alpha)`` over ``dim`` (probabilities; ``exp`` of :func:`log_policy`)."""
    _check_positive(alpha, "the soft policy")
    if isinstance(q, np.ndarray):
        return np.exp(log_policy(q, alpha, dim))
    return torch.softmax(q / alpha, dim=dim)
