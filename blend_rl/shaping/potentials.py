"""Soft values, log-policies and the composition modes that turn sub-policies into a shaped reward (tabular).

Given sub-policies with soft Q-tables ``Q_i`` (each trained on sub-reward ``r_i`` at temperature ``alpha``), the
composite learner sees, per mode:

=================== ================================================================================================
``none``            the env reward ``r`` (learning from scratch)
``value``           ``r + gamma * Phi(s') - Phi(s)`` with ``Phi = sum_i V_i`` (thesis Eq. 4.5)
``value_corrected`` the same with ``Phi = sum_i V_i - (n - 1) V_0``: every ``V_i`` carries its own entropy bonus, so
                    the plain sum counts it ``n`` times; ``V_0`` is the soft value of the zero reward under the same
                    dynamics (the entropy bonus alone), and subtracting ``n - 1`` copies leaves one
``log_policy``      ``alpha * sum_i log pi_i(a|s) = sum_i (Q_i(s, a) - V_i(s))`` *in place of* ``r`` (thesis Eq. 4.4);
                    it equals ``value`` in deterministic envs and its expectation over ``s'`` otherwise
``q_init``          ``r``, with learning warm-started from ``Q = sum_i Q_i``
``q_sum``           zero-shot: act by ``sum_i Q_i`` (Haarnoja et al. 2018), no further learning
``gpi``             zero-shot: act by ``max_i Q_i`` (generalised policy improvement, Barreto et al. 2017)
=================== ================================================================================================

``Phi`` is 0 at terminal states (the ``(1 - terminated)`` factor) and bootstrapped through time-limit truncation.
Potential-based shaping leaves the optimal soft policy unchanged (Ng et al. 1999; thesis appendix A):
``Q*_shaped = Q* - Phi``.

All rewards are described by one batched :class:`RewardSpec` so that soft value iteration (which applies it to every
outcome of the model) and Q-learning (which applies it to sampled transitions) use the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from torch import Tensor

MODES = ("none", "value", "value_corrected", "log_policy", "q_init", "q_sum", "gpi")
LEARNING_MODES = ("none", "value", "value_corrected", "log_policy", "q_init")
ZERO_SHOT_MODES = ("q_sum", "gpi")


def check_modes(modes: Sequence[str]) -> list[str]:
    """Validate mode names; raise a ValueError listing the valid ones."""
    modes = list(modes)
    if "advantage" in modes:
        raise ValueError("shaping mode 'advantage' is for neural (SAC) sub-policies: a tabular soft-Q sub-policy is "
                         "the Boltzmann policy of its own Q, so sum_i (Q_i - V_i) is log_policy exactly; use "
                         "shaping=log_policy")
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise ValueError(f"unknown shaping mode(s) {bad or '(none given)'}; valid modes are {list(MODES)}")
    if len(set(modes)) != len(modes):
        raise ValueError(f"shaping.modes lists a mode twice: {modes}")
    return modes


def soft_value(q: Tensor, alpha: float) -> Tensor:
    """``V(s) = alpha * log sum_a exp(Q(s, a) / alpha)`` over the last axis; ``alpha == 0`` gives ``max_a Q``."""
    if alpha == 0:
        return q.max(-1).values
    return alpha * torch.logsumexp(q / alpha, dim=-1)


def log_policy(q: Tensor, alpha: float) -> Tensor:
    """``log pi(a|s) = (Q - V) / alpha``, computed as a log-softmax.

    Never ``log(softmax(...))``: at low temperature the softmax underflows to exactly 0 and its log to ``-inf``.
    """
    return torch.log_softmax(q / alpha, dim=-1)


@dataclass
class RewardSpec:
    """The reward of ``L`` learners at once: ``r_l = w_l . terms + gamma (1 - done) Phi_l(s') - Phi_l(s) + b_l(s, a)``.

    Attributes:
        weights: ``(L, T)`` weight of each reward term.
        phi: ``(L, S)`` potential (zeros: no potential shaping).
        bonus: ``(L, S, A)`` state-action reward (``alpha sum_i log pi_i`` for ``log_policy``, else zeros).
        gamma: discount used in the potential difference (must equal the learner's).
    """

    weights: Tensor
    phi: Tensor
    bonus: Tensor
    gamma: float

    @property
    def n_learners(self) -> int:
        return self.weights.shape[0]

    def on_model(self, term_stack: Tensor, next_state: Tensor, terminated: Tensor) -> Tensor:
        """``(L, S, A, K)`` reward on every outcome of a model (``term_stack`` is ``(S, A, K, T)``)."""
        r = torch.einsum("sakt,lt->lsak", term_stack, self.weights)
        not_done = (~terminated).to(r.dtype)
        phi_next = self.phi[:, next_state]  # (L, S, A, K)
        r = r + self.gamma * not_done * phi_next - self.phi[:, :, None, None]
        return r + self.bonus[..., None]

    def numpy(self) -> "RewardSpecNumpy":
        return RewardSpecNumpy(self.weights.cpu().numpy(), self.phi.cpu().numpy(), self.bonus.cpu().numpy(),
                               self.gamma)


@dataclass
class RewardSpecNumpy:
    """:class:`RewardSpec` on numpy arrays, applied to sampled transitions by the model-free learner."""

    weights: np.ndarray
    phi: np.ndarray
    bonus: np.ndarray
    gamma: float

    def on_samples(self, s: np.ndarray, a: np.ndarray, terms: np.ndarray, s_next: np.ndarray,
                   terminated: np.ndarray) -> np.ndarray:
        """``(L,)`` reward of learner ``l`` for its own transition ``(s[l], a[l], terms[l], s_next[l])``."""
        rows = np.arange(len(s))
        r = (self.weights * terms).sum(-1)
        r += self.gamma * (~terminated) * self.phi[rows, s_next] - self.phi[rows, s]
        r += self.bonus[rows, s, a]
        return r


def stack_specs(specs: Sequence[RewardSpec]) -> RewardSpec:
    """Concatenate several specs along the learner axis."""
    return RewardSpec(
        weights=torch.cat([s.weights for s in specs]),
        phi=torch.cat([s.phi for s in specs]),
        bonus=torch.cat([s.bonus for s in specs]),
        gamma=specs[0].gamma,
    )


def plain_spec(weights: Tensor, n_states: int, n_actions: int, gamma: float) -> RewardSpec:
    """Unshaped rewards: one learner per row of ``weights`` (``(L, T)``)."""
    L = weights.shape[0]
    dt = weights.dtype
    return RewardSpec(weights, torch.zeros(L, n_states, dtype=dt), torch.zeros(L, n_states, n_actions, dtype=dt),
                      gamma)


def potential(mode: str, sub_q: Tensor, alpha: float, zero_q: Tensor | None = None) -> Tensor:
    """``(S,)`` potential of a potential-based mode from sub-policy tables ``sub_q`` (``(n, S, A)``)."""
    phi = soft_value(sub_q, alpha).sum(0)
    if mode == "value":
        return phi
    if mode == "value_corrected":
        if zero_q is None:
            raise ValueError("mode value_corrected needs the zero-reward soft values (SubPolicies.zero_q)")
        return phi - (sub_q.shape[0] - 1) * soft_value(zero_q, alpha)
    raise ValueError(f"mode {mode!r} has no potential")


def composite_specs(modes: Sequence[str], full_weights: Tensor, sub_q: Tensor, zero_q: Tensor | None,
                    alpha: float, gamma: float) -> tuple[RewardSpec, Tensor]:
    """Reward spec and initial Q-table for each *learning* mode in ``modes``.

    Returns:
        ``(spec, q0)`` with one learner per mode, in the order given; ``q0`` is ``(L, S, A)``.
    """
    n, S, A = sub_q.shape
    specs, q0 = [], []
    for mode in modes:
        if mode not in LEARNING_MODES:
            raise ValueError(f"{mode!r} is not a learning mode (learning modes: {list(LEARNING_MODES)})")
        spec = plain_spec(full_weights[None], S, A, gamma)
        init = torch.zeros(S, A, dtype=sub_q.dtype)
        if mode in ("value", "value_corrected"):
            spec.phi = potential(mode, sub_q, alpha, zero_q)[None]
        elif mode == "log_policy":
            spec.weights = torch.zeros_like(spec.weights)  # the log-policies replace the reward (Eq. 4.4)
            spec.bonus = (alpha * log_policy(sub_q, alpha)).sum(0)[None]
        elif mode == "q_init":
            init = sub_q.sum(0)
        specs.append(spec)
        q0.append(init)
    return stack_specs(specs), torch.stack(q0)


def zero_shot_q(mode: str, sub_q: Tensor) -> Tensor:
    """``(S, A)`` Q-table the zero-shot baselines act on."""
    if mode == "q_sum":
        return sub_q.sum(0)
    if mode == "gpi":
        return sub_q.max(0).values
    raise ValueError(f"{mode!r} is not a zero-shot mode (zero-shot modes: {list(ZERO_SHOT_MODES)})")
