"""Composition baselines for neural sub-policies: act on ``sum_i Q_i`` or on ``max_i Q_i``, or warm-start from
``sum_i Q_i``.

* ``q_sum`` (Haarnoja et al. 2018): the composed policy ``pi ~ exp(sum_i Q_i / alpha)``; evaluated greedily, its
  action is ``argmax_a sum_i Q_i(s, a)``; with ``shaping.entropy_correction=true`` (a ``zero_policy``, from
  ``shaping.zero_reward``) ``argmax_a [sum_i Q_i - (n - 1) Q_0](s, a)``: each ``Q_i`` carries its own entropy bonus;
* ``max_q``: ``argmax_a max_i Q_i(s, a)``, each ``Q_i`` on its own sub-reward. This is *not* generalised policy
  improvement (Barreto et al. 2017), which needs every sub-policy's value on the task reward; the tabular learner
  has that as ``gpi`` (:mod:`blend_rl.shaping.modes`), and so has the neural learner (:class:`GPIPolicy` over the
  per-sub-reward critics of :mod:`blend_rl.neural.gpi`).

Discrete actions are maximised exactly. For continuous actions the argmax runs over candidates: ``n_candidates``
samples from every sub-policy plus each sub-policy's own deterministic action, scored by the combined critics (the
standard practical form of both rules). No learning happens: the baseline is evaluated as it stands.

``q_init`` (:class:`SumQPrior`) is the warm start: the composite learns on the task's reward with its critic
``Q = sum_i Q_i + delta``, where ``delta`` is the learner's own network, whose output layer starts at zero, so
learning starts from the summed sub-critics (and, for SAC, an actor that follows their gradient) and corrects them.
Unlike a potential (a function of the state only), the warm start hands the learner an action ranking.
``shaping.prior_fade=[start, end]`` fades it out: the prior's weight is 1 up to ``start`` online frames and falls
linearly to 0 at ``end``, so the learner's own network takes the critic over (and, from ``end`` on, the sub-critics
cost nothing).

``gpi_init`` (:class:`GPIPrior`) is the same warm start from ``max_i Q^{pi_i}_r``, the GPI task values of the frozen
sub-policies (every sub-policy evaluated on the task reward: the successor critics of
:mod:`blend_rl.neural.gpi`, ``sum_j Psi_ij + H_i``), with the same residual and the same ``prior_fade``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from blend_rl.shaping.potentials import check_fade, linear_fade

RULES = {"q_sum": "sum", "max_q": "max"}


class ComposedPolicy:
    """A TorchRL-compatible policy (``td -> td`` with ``"action"``) composed from loaded sub-policies.

    Args:
        policies: :class:`~blend_rl.neural.checkpoint.LoadedPolicy` objects (all discrete or all continuous).
        mode: ``q_sum`` or ``max_q``.
        n_candidates: action samples per sub-policy (continuous actions only).
        zero_policy: the zero-reward policy (``q_sum`` only): the entropy-corrected score
            ``sum_i Q_i - (n - 1) Q_0``; None: the plain sum.
    """

    def __init__(
        self,
        policies,
        mode: str,
        n_candidates: int = 16,
        observation_key="observation",
        action_key="action",
        zero_policy=None,
    ):
        if mode not in RULES:
            raise ValueError(f"unknown zero-shot mode {mode!r}; choose one of {sorted(RULES)}")
        kinds = {p.discrete for p in policies}
        if len(kinds) != 1:
            raise ValueError("zero-shot composition needs sub-policies of one kind (all discrete or all continuous)")
        if zero_policy is not None:
            if mode != "q_sum":
                raise ValueError(f"the entropy correction (a zero-reward policy) applies to q_sum, not {mode}")
            if zero_policy.discrete not in kinds:
                raise ValueError("the zero-reward policy must be of the sub-policies' kind (discrete or continuous)")
        self.policies, self.rule, self.k = list(policies), RULES[mode], int(n_candidates)
        self.zero = zero_policy  # entropy correction: score sum_i Q_i - (n - 1) Q_0 (candidates: sub-policies')
        self.discrete = kinds.pop()
        self.observation_key, self.action_key = observation_key, action_key

    def _combine(self, q: torch.Tensor, q0: torch.Tensor | None = None) -> torch.Tensor:
        if self.rule == "max":
            return q.max(0).values
        return q.sum(0) if q0 is None else q.sum(0) - (q.shape[0] - 1) * q0

    def candidates(self, obs: torch.Tensor) -> torch.Tensor:
        """``(C, ..., d)`` continuous candidates: ``k`` samples of every sub-policy, then its deterministic action."""
        cands = []
        for p in self.policies:
            cands.append(p.sample(obs, self.k))  # (k, ..., d)
            with set_exploration_type(ExplorationType.DETERMINISTIC):
                cands.append(p.sample(obs, 1))
        return torch.cat(cands)

    @staticmethod
    def pick(cands: torch.Tensor, score: torch.Tensor) -> torch.Tensor:
        """The candidate of the highest ``score`` (``(C, ...)``) per state."""
        best = score.argmax(0)  # (...)
        index = best.reshape(1, *best.shape, 1).expand(1, *best.shape, cands.shape[-1])
        return cands.gather(0, index)[0]

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        if self.discrete:
            q0 = None if self.zero is None else self.zero.q_all(obs)
            return self._combine(torch.stack([p.q_all(obs) for p in self.policies]), q0).argmax(-1)
        cands = self.candidates(obs)  # (C, ..., d)
        obs_c = obs.unsqueeze(0).expand(cands.shape[0], *obs.shape)
        q0 = None if self.zero is None else self.zero.q(obs_c, cands)
        score = self._combine(torch.stack([p.q(obs_c, cands) for p in self.policies]), q0)  # (C, ...)
        return self.pick(cands, score)

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict.set(self.action_key, self.act(tensordict.get(self.observation_key)))
        return tensordict


class GPIPolicy(ComposedPolicy):
    """Generalised policy improvement (Barreto et al. 2017; max-ent: Hunt et al. 2019): act by
    ``argmax_a max_i Q^{pi_i}_r(s, a)``, every sub-policy's value on the TASK reward.

    ``task_critics[i]`` gives ``Q^{pi_i}_r`` of ``policies[i]`` through ``task_value(obs)`` (discrete: ``(..., A)``)
    or ``task_value(obs, action)`` (continuous: ``(...)``); the neural layer learns them
    (:class:`blend_rl.neural.gpi.SuccessorCritics`: ``sum_j Psi_ij + H_i``). Discrete actions are maximised
    exactly; continuous ones over the candidates of :meth:`ComposedPolicy.candidates` (``n_candidates`` samples of
    every sub-policy plus its deterministic action), scored by the maximum over the sub-policies.
    """

    def __init__(
        self, policies, task_critics, n_candidates: int = 4, observation_key="observation", action_key="action"
    ):
        policies, task_critics = list(policies), list(task_critics)
        if not policies:
            raise ValueError("shaping=gpi needs at least one sub-policy (shaping.subpolicies)")
        if len(task_critics) != len(policies):
            raise ValueError(
                f"GPI needs one task critic per sub-policy: {len(policies)} sub-policies, {len(task_critics)} critics"
            )
        super().__init__(policies, "max_q", n_candidates, observation_key, action_key)
        self.critics = task_critics

    def score(self, obs: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        """``max_i Q^{pi_i}_r``: discrete ``(..., A)`` (``action=None``), continuous ``(...)`` at ``action``."""
        return torch.stack([c.task_value(obs, action) for c in self.critics]).max(0).values

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        if self.discrete:
            return self.score(obs).argmax(-1)
        cands = self.candidates(obs)
        return self.pick(cands, self.score(obs.unsqueeze(0).expand(cands.shape[0], *obs.shape), cands))


class _FadingPrior:
    """What the two warm starts share: :attr:`weight`, moved by :meth:`at_frames` along ``fade``."""

    fade: tuple[float, float] | None = None
    weight: float = 1.0

    def at_frames(self, frames: int) -> float:
        """Set (and return) :attr:`weight` for a run at ``frames`` online frames."""
        if self.fade is not None:
            self.weight = linear_fade(frames, *self.fade)
        return self.weight


class SumQPrior(_FadingPrior):
    """``sum_i Q_i`` of frozen sub-policies, the critic prior of the warm start ``shaping=q_init``.

    Added to the composite's own values by :meth:`add_to`: at ``(obs, action)`` for SAC sub-policies
    (differentiable in ``action``: the composite's actor follows ``grad_a (prior + delta)``), or as ``(B, A)``
    values of ``obs`` for soft-Q ones. Each ``Q_i`` is what its
    sub-policy's critic used (SAC: the minimum over its twin Q-nets).

    The prior is scaled by :attr:`weight` (1 unless ``fade`` is set; :meth:`at_frames` moves it). The weight is a
    function of the run's frame count, so a checkpoint needs nothing more to resume it.

    With ``zero_policy`` (``shaping.entropy_correction=true``, the run of ``shaping.zero_reward``) the prior is
    ``sum_i Q_i - (n - 1) Q_0``: :attr:`coefs` are the members' coefficients (saved with them in ``policy.pt``).

    Args:
        policies: :class:`~blend_rl.neural.checkpoint.LoadedPolicy` objects, all SAC or all soft-Q.
        zero_policy: the zero-reward policy of the same kind, or None (the plain sum).
        fade: ``(start, end)`` online frames: weight 1 up to ``start``, linear to 0 at ``end`` (None: always 1).
    """

    def __init__(self, policies, fade=None, zero_policy=None):
        policies = list(policies)
        if not policies:
            raise ValueError("shaping=q_init needs at least one sub-policy (shaping.subpolicies)")
        kinds = {p.discrete for p in (*policies, *([zero_policy] if zero_policy is not None else []))}
        if len(kinds) != 1:
            raise ValueError("shaping=q_init sums sub-policies of one kind (all SAC or all soft-Q)")
        n = len(policies)
        # entropy correction: sum_i Q_i - (n - 1) Q_0 (each Q_i counts the entropy bonus once; n = 1: no term)
        self.policies = policies + ([zero_policy] if zero_policy is not None and n > 1 else [])
        self.coefs = [1.0] * n + [-(n - 1.0)] * (len(self.policies) - n)
        self.discrete = kinds.pop()
        self.fade = check_fade(fade, "shaping.prior_fade")
        self.weight = 1.0

    def add_to(self, q: torch.Tensor, obs: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        """``q + weight * sum_i Q_i``: soft-Q ``(..., A)`` values of ``obs``, or SAC values ``(K, B)`` at
        ``(obs, action)``; at weight 0 (faded out) ``q`` itself, without evaluating the sub-critics."""
        if not self.weight:
            return q
        if self.discrete:
            prior = sum(c * p.q_all(obs) for c, p in zip(self.coefs, self.policies))
        else:
            prior = sum(c * p.q_differentiable(obs, action) for c, p in zip(self.coefs, self.policies)).reshape(-1)
        return q + (prior if self.weight == 1.0 else self.weight * prior)

    def payloads(self) -> list[dict]:
        """The sub-policies' ``policy.pt`` payloads, which the composite's ``policy.pt`` embeds (it stands alone)."""
        return [p.source for p in self.policies]

    def saved_entries(self) -> dict:
        """What the composite's ``policy.pt`` carries for this prior
        (:func:`blend_rl.neural.saved_policy.save_policy`)."""
        return {
            "q_prior": self.payloads(),
            "q_prior_coefs": [float(c) for c in self.coefs],  # entropy correction: - (n-1) on Q_0
            "q_prior_weight": float(self.weight),  # < 1 while shaping.prior_fade fades it
        }


class GPIPrior(_FadingPrior):
    """``max_i Q^{pi_i}_r`` of frozen sub-policies, the critic prior of the warm start ``shaping=gpi_init``.

    ``critics[i]`` is sub-policy ``i``'s value on the task reward through ``task_q(obs)`` (discrete: ``(..., A)``)
    or ``task_q(obs, action)`` (continuous: ``(...)``, differentiable in ``action``): the
    :class:`~blend_rl.neural.networks.SuccessorCritics` (``sum_j Psi_ij + H_i``) that ``shaping=gpi`` fits too.
    Used as :class:`SumQPrior` is (``add_to``, ``weight``, ``at_frames``, ``shaping.prior_fade``); ``policy.pt``
    carries the critics (``gpi_prior``), so the file stands alone.

    Args:
        critics: one task critic per sub-policy, all discrete or all continuous.
        fade: ``(start, end)`` online frames: weight 1 up to ``start``, linear to 0 at ``end`` (None: always 1).
    """

    def __init__(self, critics, fade=None):
        critics = list(critics)
        if not critics:
            raise ValueError("shaping=gpi_init needs at least one sub-policy (shaping.subpolicies)")
        kinds = {bool(c.discrete) for c in critics}
        if len(kinds) != 1:
            raise ValueError("shaping=gpi_init composes sub-policies of one kind (all SAC or all soft-Q)")
        self.critics, self.discrete = critics, kinds.pop()
        self.fade = check_fade(fade, "shaping.prior_fade")
        self.weight = 1.0

    def value(self, obs: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        """``max_i Q^{pi_i}_r``: discrete ``(..., A)`` (``action=None``), continuous ``(...)`` at ``action``."""
        return torch.stack([c.task_q(obs, action) for c in self.critics]).max(0).values

    def add_to(self, q: torch.Tensor, obs: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        """``q + weight * max_i Q^{pi_i}_r``, shapes as :meth:`SumQPrior.add_to`; at weight 0 ``q`` itself."""
        if not self.weight:
            return q
        prior = self.value(obs) if self.discrete else self.value(obs, action).reshape(-1)
        return q + (prior if self.weight == 1.0 else self.weight * prior)

    def saved_entries(self) -> dict:
        """What the composite's ``policy.pt`` carries for this prior: the critics' payloads and the weight."""
        return {"gpi_prior": [c.payload() for c in self.critics], "q_prior_weight": float(self.weight)}
