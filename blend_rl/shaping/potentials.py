"""The tabular composition rules that turn sub-policies into a shaped reward.

The modes themselves (names, what each needs, its kind) are registered in :mod:`blend_rl.shaping.modes`; this
module holds their tabular rules. Given sub-policies with soft Q-tables ``Q_i`` (each trained on sub-reward ``r_i``
at temperature ``alpha``):

* potentials (``value``, ``value_corrected``): ``r + gamma * Phi(s') - Phi(s)`` with ``Phi = sum_i beta_i V_i``,
  corrected by ``- (sum_i beta_i - 1) V_0`` (``shaping.weights``: the ``beta_i``, default 1; ``V_0``: soft value of the
  zero reward, the entropy bonus alone), times a fade ``f(x)`` (``shaping.scale_fade=[start, end]``: 1 up to
  ``start``, linear to 0 at ``end``, in the learner's steps or iterations);
* ``log_policy``: ``alpha * sum_i log pi_i(a|s) = sum_i (Q_i(s, a) - V_i(s))`` *in place of* ``r`` (thesis Eq. 4.4);
* ``q_init`` / ``q_sum``: the prior ``sum_i Q_i`` (``entropy_correction``: ``- (n - 1) Q_0``) as the learner's
  initial table / the table acted on; ``gpi_init``: the learner's initial table ``max_i Q^{pi_i}_r`` (what ``gpi``
  acts on);
* ``max_q``: act on ``max_i Q_i`` (own values, not GPI); ``gpi``: act on ``max_i Q^{pi_i}_r`` from the sub-policies'
  evaluations on every sub-reward (:mod:`blend_rl.tabular.policy_eval`).

``Phi`` is 0 at terminal states (the ``(1 - terminated)`` factor) and bootstrapped through time-limit truncation.
Potential-based shaping leaves the optimal soft policy unchanged (Ng et al. 1999; thesis appendix A):
``Q*_shaped = Q* - Phi``; with a fade it does so once the fade has ended.

All rewards are described by one batched :class:`RewardSpec` so that soft value iteration (which applies it to every
outcome of the model) and Q-learning (which applies it to sampled transitions) use the same numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from blend_rl.shaping.modes import TABULAR_MODES, learning_modes, weights_count_message, zero_shot_modes
from blend_rl.shaping.modes import check_modes as _check_modes
from blend_rl.shaping.values import log_policy, soft_value

MODES = TABULAR_MODES  # the tabular modes (registry: blend_rl.shaping.modes)
LEARNING_MODES = learning_modes("tabular")
ZERO_SHOT_MODES = zero_shot_modes("tabular")


def check_modes(modes: Sequence[str]) -> list[str]:
    """Validate tabular mode names; raise a ValueError listing the valid ones."""
    if "advantage" in modes:
        raise ValueError(
            "shaping mode 'advantage' is for neural (SAC) sub-policies: a tabular soft-Q sub-policy is "
            "the Boltzmann policy of its own Q, so sum_i (Q_i - V_i) is log_policy exactly; use "
            "shaping=log_policy"
        )
    return _check_modes(modes, "tabular")


@dataclass
class RewardSpec:
    """The reward of ``L`` learners at once: ``r_l = w_l . terms + gamma (1 - done) Phi_l(s') - Phi_l(s) + b_l(s, a)``.

    Attributes:
        weights: ``(L, T)`` weight of each reward term.
        phi: ``(L, S)`` potential (zeros: no potential shaping).
        bonus: ``(L, S, A)`` state-action reward (``alpha sum_i log pi_i`` for ``log_policy``, else zeros).
        gamma: discount used in the potential difference (must equal the learner's).
        fade: ``(L, 2)`` ``[start, end]`` of each learner's potential fade (``Phi`` scaled by 1 up to ``start``,
            linearly to 0 at ``end``, in the learner's steps / iterations; ``inf`` = no fade), or None (no fade).
    """

    weights: Tensor
    phi: Tensor
    bonus: Tensor
    gamma: float
    fade: Tensor | None = None

    @property
    def n_learners(self) -> int:
        return self.weights.shape[0]

    def on_model(self, term_stack: Tensor, next_state: Tensor, terminated: Tensor, x: int | None = None) -> Tensor:
        """``(L, S, A, K)`` reward on every outcome of a model (``term_stack`` is ``(S, A, K, T)``) at step ``x``."""
        r = torch.einsum("sakt,lt->lsak", term_stack, self.weights)
        not_done = (~terminated).to(r.dtype)
        phi = (
            self.phi
            if self.fade is None
            else self.phi
            * torch.from_numpy(fade_scale(self.fade.cpu().numpy(), 0 if x is None else x)).to(self.phi)[:, None]
        )
        phi_next = phi[:, next_state]  # (L, S, A, K)
        r = r + self.gamma * not_done * phi_next - phi[:, :, None, None]
        return r + self.bonus[..., None]

    def numpy(self) -> RewardSpecNumpy:
        return RewardSpecNumpy(
            self.weights.cpu().numpy(),
            self.phi.cpu().numpy(),
            self.bonus.cpu().numpy(),
            self.gamma,
            None if self.fade is None else self.fade.cpu().numpy(),
        )


def linear_fade(x: float, start: float, end: float) -> float:
    """The weight of a fade at step ``x``: 1 up to ``start``, linearly 0 at ``end`` (``shaping.scale_fade`` of the
    neural potentials, ``shaping.prior_fade`` of the warm starts; :func:`fade_scale` is its per-learner array form)."""
    return 1.0 if x <= start else 0.0 if x >= end else (end - x) / (end - start)


def fade_scale(fade: np.ndarray, x: int) -> np.ndarray:
    """``(L,)`` potential scale at step ``x`` for fades ``(L, 2)`` ``[start, end]`` (``inf``: never fades)."""
    start, end = fade[:, 0], fade[:, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        lin = np.where(end > start, (end - x) / np.where(end > start, end - start, 1.0), 0.0)
    return np.where(x <= start, 1.0, np.where(x >= end, 0.0, lin))


@dataclass
class RewardSpecNumpy:
    """:class:`RewardSpec` on numpy arrays, applied to sampled transitions by the model-free learner."""

    weights: np.ndarray
    phi: np.ndarray
    bonus: np.ndarray
    gamma: float
    fade: np.ndarray | None = None

    def on_samples(
        self, s: np.ndarray, a: np.ndarray, terms: np.ndarray, s_next: np.ndarray, terminated: np.ndarray, x: int = 0
    ) -> np.ndarray:
        """``(L,)`` reward of learner ``l`` for its own transition ``(s[l], a[l], terms[l], s_next[l])`` at step
        ``x`` (which only a fading potential reads)."""
        rows = np.arange(len(s))
        r = (self.weights * terms).sum(-1)
        dphi = self.gamma * (~terminated) * self.phi[rows, s_next] - self.phi[rows, s]
        r += dphi if self.fade is None else fade_scale(self.fade, x) * dphi
        r += self.bonus[rows, s, a]
        return r


def stack_specs(specs: Sequence[RewardSpec]) -> RewardSpec:
    """Concatenate several specs along the learner axis."""
    fade = None
    if any(s.fade is not None for s in specs):
        fade = torch.cat(
            [
                torch.full((s.n_learners, 2), float("inf"), dtype=torch.float64) if s.fade is None else s.fade.double()
                for s in specs
            ]
        )
    return RewardSpec(
        weights=torch.cat([s.weights for s in specs]),
        phi=torch.cat([s.phi for s in specs]),
        bonus=torch.cat([s.bonus for s in specs]),
        gamma=specs[0].gamma,
        fade=fade,
    )


def plain_spec(weights: Tensor, n_states: int, n_actions: int, gamma: float) -> RewardSpec:
    """Unshaped rewards: one learner per row of ``weights`` (``(L, T)``)."""
    L = weights.shape[0]
    dt = weights.dtype
    return RewardSpec(weights, torch.zeros(L, n_states, dtype=dt), torch.zeros(L, n_states, n_actions, dtype=dt), gamma)


def check_weights(weights, n: int) -> Tensor | None:
    """``shaping.weights`` as an ``(n,)`` tensor (None: all 1); a clear error for a wrong length or type."""
    if weights is None:
        return None
    try:
        w = torch.tensor([float(x) for x in weights], dtype=torch.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"shaping.weights={weights!r}: give one number per sub-policy (beta_i in "
            f"Phi = sum_i beta_i V_i), e.g. shaping.weights=[0.5,1.0], or null for all 1"
        ) from None
    wrong = weights_count_message(list(weights), n)
    if wrong:
        raise ValueError(wrong)
    return w


#: what each fade key fades, and an example value, for :func:`check_fade`'s messages
FADES = {
    "shaping.scale_fade": ("the potential's scale", "in the learner's steps or iterations", "[20000,60000]"),
    "shaping.prior_fade": ("the warm start's weight", "in online frames", "[2000,10000]"),
}


def check_fade(fade, key: str = "shaping.scale_fade") -> tuple[float, float] | None:
    """``key``'s ``[start, end]`` (a :func:`linear_fade`) as ``(start, end)``, or None; one clear line for anything
    else. ``key``: ``shaping.scale_fade`` (the potentials) or ``shaping.prior_fade`` (the warm starts)."""
    if fade is None:
        return None
    what, unit, example = FADES[key]
    try:
        start, end = (float(x) for x in fade)
    except (TypeError, ValueError):
        raise ValueError(
            f"{key}={fade!r}: give [start, end] ({what} is 1 up to start and falls linearly to 0 at end, {unit}), "
            f"e.g. {key}={example}, or null to keep it"
        ) from None
    if not 0 <= start <= end:
        raise ValueError(f"{key}={[start, end]}: need 0 <= start <= end")
    return start, end


def potential(
    mode: str, sub_q: Tensor, alpha: float, zero_q: Tensor | None = None, weights: Tensor | None = None
) -> Tensor:
    """``(S,)`` potential of a potential-based mode from sub-policy tables ``sub_q`` (``(n, S, A)``).

    ``Phi = sum_i beta_i V_i`` (``value``), minus ``(sum_i beta_i - 1) V_0`` (``value_corrected``): the entropy bonus
    that each ``V_i`` carries is counted ``sum_i beta_i`` times by the weighted sum, once after the correction.
    """
    n = sub_q.shape[0]
    beta = torch.ones(n, dtype=sub_q.dtype) if weights is None else weights.to(sub_q.dtype)
    phi = torch.einsum("n,ns->s", beta, soft_value(sub_q, alpha))
    if mode == "value":
        return phi
    if mode == "value_corrected":
        if zero_q is None:
            raise ValueError("mode value_corrected needs the zero-reward soft values (SubPolicies.zero_q)")
        return phi - (beta.sum() - 1) * soft_value(zero_q, alpha)
    raise ValueError(f"mode {mode!r} has no potential")


def q_prior(sub_q: Tensor, zero_q: Tensor | None = None, entropy_correction: bool = False) -> Tensor:
    """``(S, A)`` the composed prior of ``q_init`` / ``q_sum``: ``sum_i Q_i`` (``- (n - 1) Q_0`` when corrected).

    Each ``Q_i`` includes its sub-policy's future entropy bonus; the plain sum counts it ``n`` times, the corrected
    one once (exact for ``n = 1``: the correction is zero).
    """
    prior = sub_q.sum(0)
    if entropy_correction:
        if zero_q is None:
            raise ValueError("shaping.entropy_correction=true needs the zero-reward soft Q-table (SubPolicies.zero_q)")
        prior = prior - (sub_q.shape[0] - 1) * zero_q
    return prior


def composite_specs(
    modes: Sequence[str],
    full_weights: Tensor,
    sub_q: Tensor,
    zero_q: Tensor | None,
    alpha: float,
    gamma: float,
    *,
    weights: Tensor | None = None,
    entropy_correction: bool = False,
    scale_fade=None,
    evals: Tensor | None = None,
) -> tuple[RewardSpec, Tensor]:
    """Reward spec and initial Q-table for each *learning* mode in ``modes``.

    ``weights`` (the ``beta_i``) and ``scale_fade`` apply to the potentials; ``entropy_correction`` to ``q_init``;
    ``evals`` (``(n, C + 1, S, A)``, see :func:`zero_shot_q`) is what ``gpi_init`` starts from.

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
            spec.phi = potential(mode, sub_q, alpha, zero_q, weights)[None]
            if scale_fade is not None:
                spec.fade = torch.tensor([list(scale_fade)], dtype=torch.float64)
        elif mode == "log_policy":
            spec.weights = torch.zeros_like(spec.weights)  # the log-policies replace the reward (Eq. 4.4)
            spec.bonus = (alpha * log_policy(sub_q, alpha)).sum(0)[None]
        elif mode == "q_init":
            init = q_prior(sub_q, zero_q, entropy_correction)
        elif mode == "gpi_init":
            init = gpi_table(evals, mode)
        specs.append(spec)
        q0.append(init)
    return stack_specs(specs), torch.stack(q0)


def gpi_table(evals: Tensor | None, mode: str = "gpi") -> Tensor:
    """``(S, A)`` ``max_i Q^{pi_i}_r`` from ``evals`` (``(n, C + 1, S, A)``): what ``gpi`` acts on and ``gpi_init``
    starts from."""
    if evals is None:
        raise ValueError(
            f"shaping={mode} needs every sub-policy evaluated on every sub-reward (SubPolicies.evals); "
            "these sub-policies have none: train them again in this run (shaping.subpolicies_from=null) "
            "or with the current code"
        )
    # Q^{pi_i}_r = sum_j Psi_ij + H_i (the task reward is the sum of the sub-rewards; entropy counted once)
    return (evals[:, :-1].sum(1) + evals[:, -1]).max(0).values


def zero_shot_q(
    mode: str,
    sub_q: Tensor,
    zero_q: Tensor | None = None,
    evals: Tensor | None = None,
    entropy_correction: bool = False,
) -> Tensor:
    """``(S, A)`` Q-table the zero-shot modes act on.

    ``evals`` (``(n, C + 1, S, A)``, :func:`blend_rl.tabular.policy_eval.evaluate_subpolicies` or the learned
    tables of tabular soft Q): every sub-policy on every sub-reward plus its entropy term; ``gpi`` needs it.
    """
    if mode == "q_sum":
        return q_prior(sub_q, zero_q, entropy_correction)
    if mode == "max_q":
        return sub_q.max(0).values
    if mode == "gpi":
        return gpi_table(evals, mode)
    raise ValueError(f"{mode!r} is not a zero-shot mode (zero-shot modes: {list(ZERO_SHOT_MODES)})")
