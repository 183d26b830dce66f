"""``ValueShaping``: the blending method as a TorchRL ``Transform``, for neural sub-policies.

Given frozen sub-policies with soft values ``V_i`` and log-policies ``log pi_i``, the transform rewrites the reward:

* ``value``:           ``r + gamma (1 - terminated) Phi(s') - Phi(s)``,  ``Phi = sum_i beta_i V_i``;
* ``value_corrected``: the same with ``Phi = sum_i beta_i V_i - (sum_i beta_i - 1) V_0``, ``V_0`` the soft value of
  the zero reward (each ``V_i`` carries its own entropy bonus; the weighted sum counts it ``sum_i beta_i`` times,
  the correction leaves it once);
* ``log_policy``:      ``sum_i alpha_i log pi_i(a|s)`` in place of ``r`` (thesis Eq. 4.4);
* ``advantage``:       ``sum_i (Q_i(s,a) - V_i(s))`` in place of ``r``: Eq. 4.4 through the sub-policies' critics
  instead of their actors. The two are equal where each sub-policy is the Boltzmann policy of its own critic
  (always for soft Q-learning); a SAC actor is only an approximation of it, whose tails can be far narrower than
  ``exp(Q_i / alpha)`` (RESULTS.md, drum blending), and this mode does not read them.

``Phi`` is 0 at terminal states and bootstrapped through time-limit truncation (only ``terminated`` masks it).
The weights ``beta_i`` (``shaping.weights``, default 1) and a fade of the shaping term (``shaping.scale_fade=[start,
end]``: :class:`PotentialFade`, the scale 1 up to ``start`` online frames, linearly 0 at ``end``, then the reward
unchanged) apply to the two potentials, as the tabular learner's do (:mod:`blend_rl.shaping.potentials`).

It works in two places, with the same numbers:

* in the env (``TransformedEnv(env, ValueShaping(...))``, collector side): ``_step`` shapes every transition;
* on replay-buffer samples (``buffer.append_transform(ValueShaping(...))``): the raw reward is stored and shaped
  on sample, so the potential can change without refilling the buffer.

A fade in the env keeps each transition's shaping term with the scale it was collected at (``("shaping", "term")``,
``("shaping", "scale")``), and :class:`FadeOnSample` on the replay buffer gives every sampled batch the scale of
*now*: the replay never mixes scales, and once the scale is 0 every stored transition carries its unshaped reward
(a faded potential ends on the original task, as a fade on replay does).

The raw reward is kept under ``raw_reward_key`` and the potential terms under ``("shaping", ...)`` so that they can
be logged separately. Sub-policy networks are held outside the module tree: they are never trainable parameters
and never end up in the composite's ``state_dict`` or checkpoints.

Soft values come from :class:`SoftValue` objects: :class:`DiscreteSoftQValue` (soft Q-learning:
``V = alpha logsumexp(Q / alpha)``) and :class:`SACSoftValue` (SAC: ``V(s) = E_{a~pi}[min_k Q_k(s, a) - alpha
log pi(a|s)]`` from ``K`` action samples drawn with *fixed* noise, so that ``Phi`` is a deterministic function of
the state, as potential-based shaping requires).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Protocol

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from blend_rl.shaping.potentials import check_fade, linear_fade
from blend_rl.shaping.values import log_policy, soft_value

SHAPING_MODES = ("value", "value_corrected", "log_policy", "advantage")
#: Where a transition keeps its potential term and (with a fade) the scale that term was made at.
TERM_KEY, SCALE_KEY = ("shaping", "term"), ("shaping", "scale")
#: The modes whose state-action reward replaces ``r`` (the others add a potential term to it).
REPLACING_MODES = ("log_policy", "advantage")


class SoftValue(Protocol):
    """A frozen MaxEnt sub-policy seen through its soft value and its log-policy."""

    alpha: float

    def value(self, obs: Tensor) -> Tensor:
        """``V(s)``, shape ``obs.shape[:-1]``."""

    def log_prob(self, obs: Tensor, action: Tensor) -> Tensor:
        """``log pi(a|s)``, shape ``obs.shape[:-1]``."""

    def q(self, obs: Tensor, action: Tensor) -> Tensor:
        """``Q(s, a)``, shape ``obs.shape[:-1]`` (the critic ``value`` is the soft maximum of)."""


class DiscreteSoftQValue:
    """Soft values of a discrete soft-Q network ``q_fn(obs) -> (..., A)``.

    Actions may be indices (``(...,)`` or ``(..., 1)``) or one-hot (``(..., A)``, TorchRL's default for discrete
    specs).
    """

    def __init__(self, q_fn: Callable[[Tensor], Tensor], alpha: float):
        self.q_fn, self.alpha = q_fn, float(alpha)

    def value(self, obs):
        return soft_value(self.q_fn(obs), self.alpha)

    def log_prob(self, obs, action):
        return self._at(log_policy(self.q_fn(obs), self.alpha), action)

    def q(self, obs, action):
        return self._at(self.q_fn(obs), action)

    @staticmethod
    def _at(table: Tensor, action: Tensor) -> Tensor:
        """``table[..., a]`` for index or one-hot actions."""
        if action.shape == table.shape:  # one-hot
            return (table * action.to(table.dtype)).sum(-1)
        index = action.long()
        if index.shape != table.shape[:-1]:
            index = index.reshape(table.shape[:-1])
        return table.gather(-1, index[..., None])[..., 0]


def fixed_noise(n_samples: int, action_dim: int, seed: int = 0) -> Tensor:
    """The base noise ``(K, action_dim)`` behind a SAC soft value: the same for every state and every call."""
    return torch.randn(n_samples, action_dim, generator=torch.Generator().manual_seed(seed))


def _fixed_noise_actions(dist, eps: Tensor) -> tuple[Tensor, Tensor]:
    """Actions ``(K, ..., d)`` and their log-probabilities ``(K, ...)`` from base noise ``eps`` ``(K, d)``.

    Supports a (tanh-)transformed Normal, as TorchRL's ``TanhNormal``, and a plain (Independent) Normal. The noise is
    the same for every state, which makes the Monte-Carlo value a deterministic function of the state.
    """
    base = getattr(dist, "base_dist", dist)
    transforms = getattr(dist, "transforms", [])
    mean, std = base.mean, base.stddev
    shape = (eps.shape[0],) + (1,) * (mean.dim() - 1) + (eps.shape[-1],)
    x = mean.unsqueeze(0) + std.unsqueeze(0) * eps.reshape(shape)
    logp = base.log_prob(x)
    y = x
    for t in transforms:
        y_next = t(y)
        ladj = t.log_abs_det_jacobian(y, y_next)
        logp = logp - (ladj.sum(-1) if ladj.dim() == logp.dim() + 1 else ladj)
        y = y_next
    return y, logp


def _flat_transforms(transforms):
    """The transforms of a ``TransformedDistribution`` with every ``ComposeTransform`` opened into its parts."""
    for t in transforms:
        if isinstance(t, torch.distributions.ComposeTransform):
            yield from _flat_transforms(t.parts)
        else:
            yield t


class SACSoftValue:
    """Soft values of a SAC sub-policy.

    Args:
        dist_fn: ``obs -> torch.distributions.Distribution`` over actions (the actor).
        q_fn: ``(obs, action) -> (...,)`` the critic (the minimum over the twin critics).
        alpha: the sub-policy's (fixed) temperature.
        n_samples: ``K``, the number of action samples in ``V(s) = mean_j [Q(s, a_j) - alpha log pi(a_j|s)]``.
        action_dim: action dimension (for the fixed noise).
        seed: seed of the fixed base noise.
    """

    def __init__(self, dist_fn, q_fn, alpha: float, n_samples: int, action_dim: int, seed: int = 0):
        if n_samples < 1:
            raise ValueError(f"SACSoftValue needs n_samples >= 1 (got {n_samples})")
        self.dist_fn, self.q_fn, self.alpha = dist_fn, q_fn, float(alpha)
        self.eps = fixed_noise(n_samples, action_dim, seed)

    def value(self, obs):
        dist = self.dist_fn(obs)
        actions, logp = _fixed_noise_actions(dist, self.eps.to(obs.device, obs.dtype))
        K = actions.shape[0]
        obs_k = obs.unsqueeze(0).expand(K, *obs.shape)
        q = self.q_fn(obs_k, actions)
        return (q - self.alpha * logp).mean(0)

    def q(self, obs, action):
        return self.q_fn(obs, action)

    def log_prob(self, obs, action):
        dist = self.dist_fn(obs)
        if hasattr(dist, "transforms") and dist.transforms:
            # log-prob of a squashed action: invert the transforms one by one (TorchRL's TanhNormal over a box is
            # tanh then an affine map), clamping the tanh's output just inside +-1 (tanh is open) before inverting
            # it, so that actions on the box's edge stay finite whatever the box.
            parts = list(_flat_transforms(dist.transforms))
            x = action
            for t in reversed(parts):
                if isinstance(t, torch.distributions.TanhTransform):
                    x = x.clamp(-1 + 1e-6, 1 - 1e-6)
                x = t.inv(x)
            y, logp = x, dist.base_dist.log_prob(x)
            for t in parts:
                y_next = t(y)
                ladj = t.log_abs_det_jacobian(y, y_next)
                logp = logp - (ladj.sum(-1) if ladj.dim() == logp.dim() + 1 else ladj)
                y = y_next
            return logp
        return dist.log_prob(action)


class _StackedMLP:
    """``N`` MLPs of one layer structure applied as one: ``(N, B, in) -> (N, B, out)`` with ``baddbmm``.

    A one-env step asks each frozen network for a handful of rows, where the cost of a ``Linear`` call is its
    overhead, not its arithmetic: one batched matmul per layer for all ``N`` networks replaces ``N`` calls.
    """

    def __init__(self, nets: Sequence[torch.nn.Sequential]):
        structure = [[type(m) for m in net] for net in nets]
        if any(s != structure[0] for s in structure):
            raise ValueError("_StackedMLP needs networks of one layer structure")
        # ("linear", weight^T (N, in, out), bias (N, 1, out)) | ("norm", weight (N, 1, d), bias (N, 1, d), eps)
        # | an activation module
        self.layers: list = []
        for layer in zip(*[list(net) for net in nets]):
            if isinstance(layer[0], torch.nn.Linear):
                w = torch.stack([m.weight.detach() for m in layer]).transpose(1, 2).contiguous()
                b = torch.stack([m.bias.detach() for m in layer]).unsqueeze(1)
                self.layers.append(("linear", w, b))
            elif isinstance(layer[0], torch.nn.LayerNorm) and layer[0].elementwise_affine:
                w = torch.stack([m.weight.detach() for m in layer]).unsqueeze(1)
                b = torch.stack([m.bias.detach() for m in layer]).unsqueeze(1)
                self.layers.append(("norm", w, b, layer[0].eps))
            elif len(list(layer[0].parameters())) == 0:
                self.layers.append(layer[0])
            else:
                raise ValueError(f"_StackedMLP cannot stack a {type(layer[0]).__name__} layer with parameters")

    def __call__(self, x: Tensor) -> Tensor:
        for layer in self.layers:
            if not isinstance(layer, tuple):
                x = layer(x)
            elif layer[0] == "linear":
                x = torch.baddbmm(layer[2], x, layer[1])
            else:  # per-net affine after a shared normalisation
                x = torch.nn.functional.layer_norm(x, x.shape[-1:], eps=layer[3]) * layer[1] + layer[2]
        return x


class FusedSACPotential:
    """``Phi(s) = sum_i c_i V_i(s)`` of SAC sub-policies of one architecture, in one batched network pass.

    The same numbers as ``sum_i c_i SACSoftValue.value(s)`` with the same fixed noise (up to float summation
    order): the actors' MLPs run stacked, their ``(loc, scale)`` go through the same parameter extractor and
    ``TanhNormal``, and the ``N x C`` critics (``C`` twin Q-nets per sub-policy) run stacked on each sub-policy's
    own actions. Measured on HalfCheetah (2 sub-policies, ``n_samples=4``, one env step): ~4x less time than the
    per-network path, which is what keeps collector-side shaping cheap (``bench/sac_throughput.py --shaping``).

    Args:
        actor_mlps: per sub-policy the actor's MLP ``obs -> 2 * action_dim``.
        param_extractor: ``(..., 2 * action_dim) -> (loc, scale)`` (TorchRL's ``NormalParamExtractor``).
        critic_mlps: per sub-policy its ``C`` Q-net MLPs ``cat(obs, action) -> 1``.
        alphas: the sub-policies' temperatures; ``coefs``: the ``c_i`` (1 for ``value``; ``value_corrected``
            adds the zero-reward policy with ``-(n - 1)``).
        dist_kwargs: the actors' ``TanhNormal`` keyword arguments (``low`` / ``high``); ``eps``: the fixed base
            noise ``(K, action_dim)``.
    """

    def __init__(self, actor_mlps, param_extractor, critic_mlps, alphas, coefs, dist_kwargs: dict, eps: Tensor):
        self.n = len(actor_mlps)
        if not (self.n == len(critic_mlps) == len(alphas) == len(coefs)) or self.n == 0:
            raise ValueError("FusedSACPotential needs one actor, critic list, alpha and coefficient per sub-policy")
        self.n_critics = len(critic_mlps[0])
        if any(len(c) != self.n_critics for c in critic_mlps):
            raise ValueError("FusedSACPotential needs the same number of Q-nets per sub-policy")
        self.actor = _StackedMLP(actor_mlps)
        self.critic = _StackedMLP([net for nets in critic_mlps for net in nets])
        self.extract = param_extractor
        self.alphas = torch.tensor([float(a) for a in alphas]).reshape(self.n, 1, 1)
        self.coefs = torch.tensor([float(c) for c in coefs]).reshape(self.n, 1)
        # TorchRL's TanhNormal: a = mid + half * tanh(x) (the affine part only for a box other than [-1, 1]),
        # tanh clamped to 1 - resolution as its SafeTanhTransform does.
        low = torch.as_tensor(dist_kwargs.get("low", -1.0), dtype=torch.float32)
        high = torch.as_tensor(dist_kwargs.get("high", 1.0), dtype=torch.float32)
        self.affine = bool((low != -1.0).any() or (high != 1.0).any())
        self.mid, self.half = (high + low) / 2, (high - low) / 2
        self.eps = eps

    @torch.no_grad()
    def __call__(self, obs: Tensor) -> Tensor:
        batch = obs.shape[:-1]
        x = obs.reshape(1, -1, obs.shape[-1])  # (1, B, d)
        b = x.shape[1]
        loc, scale = self.extract(self.actor(x.expand(self.n, b, -1)))  # (N, B, A)
        # The TanhNormal of the actors, written out (its objects cost more than the networks at this batch size):
        # x = loc + scale * eps, log N(x) - log|d tanh / dx| (- log half for the box), as _fixed_noise_actions.
        eps = self.eps.to(obs.device, obs.dtype)
        k = eps.shape[0]
        eps = eps.reshape(k, 1, 1, -1)
        pre = loc + scale * eps  # (K, N, B, A)
        logp = (-0.5 * eps.square() - scale.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
        logp = logp - (2.0 * (math.log(2.0) - pre - torch.nn.functional.softplus(-2.0 * pre))).sum(-1)
        lim = 1.0 - torch.finfo(pre.dtype).resolution
        actions = pre.tanh().clamp(-lim, lim)
        if self.affine:
            half = self.half.to(pre)
            actions = self.mid.to(pre) + half * actions
            logp = logp - half.log().sum()
        inp = torch.cat([x.unsqueeze(0).expand(k, self.n, b, x.shape[-1]), actions], dim=-1)  # (K, N, B, d + A)
        inp = inp.permute(1, 0, 2, 3).reshape(self.n, 1, k * b, -1)
        inp = inp.expand(self.n, self.n_critics, k * b, inp.shape[-1]).reshape(self.n * self.n_critics, k * b, -1)
        q = self.critic(inp).reshape(self.n, self.n_critics, k, b).min(1).values  # (N, K, B)
        v = (q - self.alphas.to(q) * logp.permute(1, 0, 2)).mean(1)  # (N, B)
        return (self.coefs.to(v) * v).sum(0).reshape(batch)


class PotentialFade:
    """The scale of a potential's shaping term along the run: 1 up to ``start`` online frames, linearly 0 at
    ``end`` (``shaping.scale_fade``; the tabular :func:`~blend_rl.shaping.potentials.fade_scale` in frames).

    One object shared by every copy of the transform that holds it (a TorchRL clone is shallow), moved by the loop
    (:meth:`at_frames`, a function of the frame count: a checkpoint needs nothing for it)."""

    def __init__(self, start: float, end: float):
        self.start, self.end = check_fade([start, end])
        self.scale = 1.0

    def at_frames(self, frames: int) -> float:
        """Set (and return) :attr:`scale` for a run at ``frames`` online frames."""
        self.scale = linear_fade(float(frames), self.start, self.end)
        return self.scale


class FadeOnSample(Transform):
    """The replay-buffer half of a faded potential shaped in the env (``shaping.where=env`` with
    ``shaping.scale_fade``): each sampled transition gets the scale of now instead of the one it was collected at,

        reward = reward_raw + term * scale_now / scale_then     (0 where scale_then = 0: its term is 0 too),

    ``term`` and ``scale_then`` being what :meth:`ValueShaping.shape` stored (``("shaping", "term" / "scale")``).
    Transitions stored without their scale (none of a faded run) keep their reward. Applied by the buffer's
    ``sample()`` and by :class:`~blend_rl.neural.replay.LeanSampler` to its preallocated batch.
    """

    def __init__(self, fade: PotentialFade, reward_key="reward", raw_reward_key="reward_raw"):
        super().__init__(in_keys=[reward_key], out_keys=[reward_key])
        self.fade, self.reward_key, self.raw_reward_key = fade, reward_key, raw_reward_key

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        nxt = tensordict.get("next")
        then = nxt.get(SCALE_KEY, None)
        if then is None:
            return tensordict
        ratio = torch.where(then > 0, self.fade.scale / then.clamp_min(1e-12), torch.zeros_like(then))
        nxt.set(self.reward_key, nxt.get(self.raw_reward_key) + nxt.get(TERM_KEY) * ratio)
        return tensordict


class ValueShaping(Transform):
    """Potential-based reward shaping from frozen MaxEnt sub-policies (see the module docstring).

    Args:
        subpolicies: the sub-policies' :class:`SoftValue` objects.
        gamma: discount of the composite learner (must match it for the shaping to be potential-based).
        mode: one of :data:`SHAPING_MODES`.
        zero_value: soft value of the zero reward (:class:`SoftValue`), required by ``value_corrected``.
        observation_key, action_key, reward_key, terminated_key: TensorDict keys.
        raw_reward_key: where the unshaped reward is kept.
        potential_fn: optional faster computation of the same ``Phi(s)`` (:class:`FusedSACPotential`, built with
            the same weights); the sub-policies are still used for ``log_policy``, for the ``Q_i`` of
            ``advantage`` and by :meth:`potential` without it.
        weights: ``beta_i`` per sub-policy (``value`` / ``value_corrected``; None: all 1).
        fade: a :class:`PotentialFade` scaling the shaping term (``value`` / ``value_corrected``; None: 1).
    """

    def __init__(
        self,
        subpolicies: Sequence[SoftValue],
        *,
        gamma: float,
        mode: str = "value",
        zero_value: SoftValue | None = None,
        observation_key="observation",
        action_key="action",
        reward_key="reward",
        terminated_key="terminated",
        raw_reward_key="reward_raw",
        potential_fn: Callable[[Tensor], Tensor] | None = None,
        weights: Sequence[float] | None = None,
        fade: PotentialFade | None = None,
    ):
        if mode not in SHAPING_MODES:
            raise ValueError(f"unknown ValueShaping mode {mode!r}; valid modes are {list(SHAPING_MODES)}")
        if not subpolicies:
            raise ValueError("ValueShaping needs at least one sub-policy")
        if mode == "value_corrected" and zero_value is None:
            raise ValueError(
                "mode value_corrected needs zero_value: the soft value of the zero reward (a sub-policy "
                "trained with all reward weights 0 on the same env)"
            )
        if (weights is not None or fade is not None) and mode not in ("value", "value_corrected"):
            raise ValueError(
                f"shaping.weights / shaping.scale_fade apply to the potentials value and value_corrected, not {mode}"
            )
        if weights is not None and len(weights) != len(subpolicies):
            raise ValueError(
                f"ValueShaping got {len(weights)} weights for {len(subpolicies)} sub-policies: give one per sub-policy"
            )
        super().__init__(in_keys=[reward_key], out_keys=[reward_key])
        self.weights = [1.0] * len(subpolicies) if weights is None else [float(w) for w in weights]
        self.fade = fade
        # A tuple, not a ModuleList: the frozen networks must stay out of parameters() and state_dict().
        self._subpolicies = tuple(subpolicies)
        self._zero_value = zero_value
        self._potential_fn = potential_fn
        self.gamma, self.mode = float(gamma), mode
        self.observation_key, self.action_key = observation_key, action_key
        self.reward_key, self.terminated_key, self.raw_reward_key = reward_key, terminated_key, raw_reward_key

    # ---------------------------------------------------------------- the numbers
    @torch.no_grad()
    def potential(self, obs: Tensor) -> Tensor:
        """``Phi(s)`` for a batch of observations (``value`` / ``value_corrected``; ``sum_i V_i`` for ``advantage``)."""
        if self._potential_fn is not None:
            return self._potential_fn(obs)
        phi = sum(b * p.value(obs) for b, p in zip(self.weights, self._subpolicies))
        if self.mode == "value_corrected":
            phi = phi - (sum(self.weights) - 1) * self._zero_value.value(obs)
        return phi

    @property
    def scale(self) -> float:
        """The shaping term's scale now (1 without a fade)."""
        return 1.0 if self.fade is None else self.fade.scale

    @torch.no_grad()
    def shape(self, obs, action, next_obs, reward, terminated) -> tuple[Tensor, dict]:
        """Shaped reward (shaped like ``reward``) and the diagnostic terms."""
        if self.mode in REPLACING_MODES:
            if self.mode == "log_policy":
                bonus = sum(p.alpha * p.log_prob(obs, action) for p in self._subpolicies)
            else:  # advantage
                bonus = sum(p.q(obs, action) for p in self._subpolicies) - self.potential(obs)
            bonus = bonus.reshape(reward.shape).to(reward.dtype)
            return bonus, {self.mode: bonus}
        scale = self.scale
        if scale == 0.0:  # faded out: the reward as it is, and the sub-policies cost nothing
            zero = torch.zeros_like(reward)
            return reward, {"phi": zero, "phi_next": zero.clone(), "term": zero.clone(), **self._scale_entry(zero)}
        # One network pass for s and s' together: half the calls, which is what a one-env step pays for.
        both = self.potential(torch.stack([obs, next_obs]))
        if scale != 1.0:  # the faded potential scale * Phi (its term is scale * (gamma Phi(s') - Phi(s)))
            both = scale * both
        phi = both[0].reshape(reward.shape).to(reward.dtype)
        phi_next = both[1].reshape(reward.shape).to(reward.dtype)
        not_done = (~terminated.bool()).reshape(reward.shape).to(reward.dtype)
        term = self.gamma * not_done * phi_next - phi
        return reward + term, {"phi": phi, "phi_next": phi_next, "term": term, **self._scale_entry(term)}

    def _scale_entry(self, like: Tensor) -> dict:
        """``{"scale": the scale of this term}`` with a fade (what :class:`FadeOnSample` rescales by), else ``{}``."""
        return {} if self.fade is None else {"scale": torch.full_like(like, self.scale)}

    # ---------------------------------------------------------------- in the env (collector side)
    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        reward = next_tensordict.get(self.reward_key)
        shaped, extras = self.shape(
            tensordict.get(self.observation_key),
            tensordict.get(self.action_key),
            next_tensordict.get(self.observation_key),
            reward,
            next_tensordict.get(self.terminated_key),
        )
        next_tensordict.set(self.raw_reward_key, reward)
        next_tensordict.set(self.reward_key, shaped)
        for name, value in extras.items():
            next_tensordict.set(("shaping", name), value)
        return next_tensordict

    def _reset(self, tensordict, tensordict_reset):
        # The keys a step writes are observation-spec entries: a reset must hold them too (as zeros), or TorchRL
        # cannot stack the first step of a rollout with the next ones.
        shape = (
            tensordict_reset.batch_size
            + self.parent.full_reward_spec[self.reward_key].shape[len(tensordict_reset.batch_size) :]
        )
        zeros = torch.zeros(shape, dtype=torch.float32, device=tensordict_reset.device)
        tensordict_reset.set(self.raw_reward_key, zeros)
        for name in self._extra_names():
            tensordict_reset.set(("shaping", name), zeros.clone())
        return tensordict_reset

    def _extra_names(self) -> tuple[str, ...]:
        if self.mode in REPLACING_MODES:
            return (self.mode,)
        return ("phi", "phi_next", "term") + (() if self.fade is None else ("scale",))

    # ---------------------------------------------------------------- on replay-buffer samples
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Shape a batch of stored transitions (``obs``, ``action``, ``("next", ...)``) in place.

        The stored reward is taken as raw (copied to ``("next", raw_reward_key)`` once, so that applying the
        transform twice to the same sample does not shape twice).
        """
        nxt = tensordict.get("next")
        raw = nxt.get(self.raw_reward_key, None)
        if raw is None:
            raw = nxt.get(self.reward_key)
            nxt.set(self.raw_reward_key, raw)
        shaped, extras = self.shape(
            tensordict.get(self.observation_key),
            tensordict.get(self.action_key),
            nxt.get(self.observation_key),
            raw,
            nxt.get(self.terminated_key),
        )
        nxt.set(self.reward_key, shaped)
        for name, value in extras.items():
            nxt.set(("shaping", name), value)
        return tensordict

    # ---------------------------------------------------------------- specs
    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        reward_spec = self.parent.full_reward_spec[self.reward_key] if self.parent is not None else None
        shape = reward_spec.shape if reward_spec is not None else observation_spec.shape + (1,)
        device = observation_spec.device
        observation_spec[self.raw_reward_key] = Unbounded(shape=shape, dtype=torch.float32, device=device)
        observation_spec["shaping"] = Composite(
            {n: Unbounded(shape=shape, dtype=torch.float32, device=device) for n in self._extra_names()},
            shape=observation_spec.shape,
            device=device,
        )
        return observation_spec
