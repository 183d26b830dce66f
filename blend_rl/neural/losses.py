"""Loss modules and what each algorithm adds to the one off-policy loop.

The loop (:mod:`blend_rl.neural.loop`) is the same for every algorithm; an algorithm is only

* a TorchRL ``LossModule`` whose ``loss_*`` outputs are summed and minimised,
* a policy module that acts in the env (stochastic when collecting, deterministic when evaluating),
* the optimisers of its parameters, and a ``SoftUpdate`` of its target networks.

``algo=sac`` uses TorchRL's own ``SACLoss`` (v2: clipped double-Q, no V-net) with a fixed temperature (the default:
sub-policies trained at the same alpha have MaxEnt-consistent soft values) or a learned one. ``algo=soft_q`` uses
:class:`SoftQLoss` below. Both bootstrap through time-limit truncation: the target is masked by
``("next", "terminated")`` only, never by ``done`` (TorchRL's TD0 estimator used by ``SACLoss`` does the same).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from omegaconf import DictConfig
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import TanhNormal
from torchrl.objectives import LossModule, SACLoss, SoftUpdate, ValueEstimators
from torchrl.objectives.utils import distance_loss

from blend_rl.neural.envs import check_finite_bounds
from blend_rl.neural.networks import action_box, actor_parts, make_actor, make_discrete_q, make_qvalue
from blend_rl.shaping.values import log_policy, soft_value  # (soft_value is also imported from here)

LOSS_FUNCTIONS = ("l2", "l1", "smooth_l1")
# TorchRL's distance_loss of each algo.loss_function, reduced to the batch mean in the same op
LOSS_REDUCED = {
    "l2": torch.nn.functional.mse_loss,
    "l1": torch.nn.functional.l1_loss,
    "smooth_l1": torch.nn.functional.smooth_l1_loss,
}
# Adam options of every optimiser. ``fused=True`` (CPU fused Adam, torch >= 2.4) does each parameter's whole Adam
# step in one kernel instead of ~8 elementwise passes (mul_, lerp_, addcmul_, sqrt, div, addcdiv_, ...). Measured
# with bench/sac_throughput.py (SAC, HalfCheetah, 2x256, batch 256, 1 thread, 3 alternated pairs): +7 % loop frames
# per CPU-second (45.3 -> 48.4). Deterministic: same seed, same results.
ADAM_KWARGS: dict = {"fused": True}
# SACLoss evaluates its twin Q-nets with torch.vmap by default. On CPU the vmapped Linear becomes bmm plus a separate
# broadcast bias add (no fused addmm) behind functorch's per-op dispatch; a plain loop over the (stacked) Q-net
# parameters runs addmm and is faster here: +6 % loop frames per CPU-second (51.9 -> 55.0, 3 alternated pairs, with
# fused Adam on both sides). The parameters stay stacked, so checkpoints and SoftUpdate are unchanged.
SAC_DEACTIVATE_VMAP = True
LOG_2, LOG_SQRT_2PI = math.log(2.0), math.log(math.sqrt(2 * math.pi))
DETERMINISTIC_TYPES = (ExplorationType.DETERMINISTIC, ExplorationType.MODE, ExplorationType.MEAN)


def _action_index(action: torch.Tensor) -> torch.Tensor:
    """Integer action indices from categorical ``(...)`` (integer) or one-hot ``(..., A)`` (bool/float) actions."""
    if action.dtype == torch.bool or action.is_floating_point():
        return action.float().argmax(-1)
    return action.long()


class SoftQLoss(LossModule):
    """Neural soft Q-learning for discrete actions (Haarnoja et al. 2017, with a target network).

    ``L = E[(Q(s, a) - y)^2]``, ``y = r + gamma * (1 - terminated) * alpha * logsumexp(Q_target(s', .) / alpha)``.

    Truncation is not termination: a transition with ``("next", "truncated")=True`` and
    ``("next", "terminated")=False`` bootstraps from ``s'``. The target network lives in
    ``target_qvalue_network_params``, so TorchRL's ``SoftUpdate`` updates it.

    Args:
        qvalue_network: ``observation -> action_value (..., A)`` module.
        alpha: entropy temperature (fixed).
        gamma: discount factor.
        loss_function: ``"l2"``, ``"l1"`` or ``"smooth_l1"``.
        q_prior: the warm start ``shaping=q_init``: a frozen :class:`~blend_rl.shaping.baselines.SumQPrior` of
            soft-Q sub-policies, whose ``add_to`` adds its ``(B, A)`` values to the net's output (``Q = prior +
            delta``, the net learns ``delta``), in the prediction and the target alike.

    Outputs: ``loss_qvalue`` and the diagnostics ``alpha``, ``entropy`` (of the Boltzmann policy
    ``softmax(Q / alpha)`` at the batch states), ``q_mean`` and ``td_abs``. Writes ``td_error`` into the input.
    """

    @dataclass
    class _AcceptedKeys:
        action: NestedKey = "action"
        action_value: NestedKey = "action_value"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"
        priority: NestedKey = "td_error"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    # Annotated so that LossModule.convert_to_functional recognises the attributes it creates.
    qvalue_network: TensorDictModule
    qvalue_network_params: TensorDictParams
    target_qvalue_network_params: TensorDictParams

    def __init__(
        self, qvalue_network: TensorDictModule, *, alpha: float, gamma: float, loss_function: str = "l2", q_prior=None
    ):
        super().__init__()
        if loss_function not in LOSS_FUNCTIONS:
            raise ValueError(f"unknown loss_function {loss_function!r}; choose from {list(LOSS_FUNCTIONS)}")
        if alpha <= 0:
            raise ValueError(f"alpha must be > 0 (got {alpha})")
        self.convert_to_functional(qvalue_network, "qvalue_network", create_target_params=True)
        self.register_buffer("alpha", torch.tensor(float(alpha)))
        self.register_buffer("gamma", torch.tensor(float(gamma)))
        self.loss_function = loss_function
        self._q_prior = (q_prior,) if q_prior is not None else ()  # a tuple: not registered as a submodule

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass  # the soft Bellman target is computed here, not by a TorchRL value estimator

    @property
    def in_keys(self):
        obs = list(self.qvalue_network.in_keys)
        return [
            self.tensor_keys.action,
            *obs,
            *[("next", k) for k in obs],
            ("next", self.tensor_keys.reward),
            ("next", self.tensor_keys.terminated),
        ]

    @property
    def out_keys(self):
        return ["loss_qvalue", "alpha", "entropy", "q_mean", "td_abs"]

    def _q(self, tensordict: TensorDictBase, params) -> torch.Tensor:
        td = tensordict.select(*self.qvalue_network.in_keys)
        with params.to_module(self.qvalue_network):
            q = self.qvalue_network(td).get(self.tensor_keys.action_value)
        if self._q_prior:
            q = self._q_prior[0].add_to(q, td.get(self.qvalue_network.in_keys[0]))
        return q

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        q = self._q(tensordict, self.qvalue_network_params)  # (B, A)
        index = _action_index(tensordict.get(self.tensor_keys.action))
        q_sa = q.gather(-1, index.unsqueeze(-1)).squeeze(-1)
        with torch.no_grad():
            nxt = tensordict.get("next")
            v_next = soft_value(self._q(nxt, self.target_qvalue_network_params), self.alpha)
            reward = nxt.get(self.tensor_keys.reward).reshape(v_next.shape)
            # Mask on termination only: a time-limit truncation still bootstraps from s'.
            not_terminated = (~nxt.get(self.tensor_keys.terminated).reshape(v_next.shape)).to(v_next.dtype)
            target = reward + self.gamma * not_terminated * v_next
            td_error = q_sa.detach() - target
            log_pi = log_policy(q.detach(), self.alpha)
            entropy = -(log_pi.exp() * log_pi).sum(-1).mean()
        tensordict.set(self.tensor_keys.priority, td_error.pow(2))
        loss = distance_loss(q_sa, target, loss_function=self.loss_function).mean()
        return TensorDict(
            {
                "loss_qvalue": loss,
                "alpha": self.alpha.clone(),
                "entropy": entropy,
                "q_mean": q_sa.detach().mean(),
                "td_abs": td_error.abs().mean(),
            },
            [],
        )


class LeanSACLoss(SACLoss):
    """TorchRL's ``SACLoss`` (v2) with ``forward`` computed on plain tensors: same parameters, same numbers.

    Everything but :meth:`forward` is the parent's: the actor and the stacked Q-net parameters
    (``actor_network_params``, ``qvalue_network_params``, ``target_qvalue_network_params``), ``log_alpha``, the
    target-entropy rule, the state dict (so checkpoints and ``policy.pt`` are unchanged), ``SoftUpdate``. The
    parent's forward spends its time on TensorDict plumbing (selecting, cloning and expanding tensordicts, swapping
    parameters into modules with ``to_module`` for every call, a value estimator building its own tensordict); this
    one reads five tensors from the batch and runs the same maths directly: measured ~30 % less time per update
    (batch 256, 2x256 MLPs, 1 CPU thread: 16.4 -> 11.8 ms; ``bench/sac_throughput.py`` measures the whole loop).

    The maths (identical to ``SACLoss`` v2 with a TD(0) target, drawing its random numbers in the same order, so the
    same seed gives the same losses and gradients to rounding, ~1e-7 relative, which ``tests/test_sac_loss.py``
    checks against the parent; the hot path is written for few ops per update, each tiny op between the matmuls
    costing ~10 us on a CPU):

    * ``y = r + gamma (1 - terminated) (min_k Q'_k(s', a') - alpha log pi(a'|s'))``, ``a' ~ pi(.|s')`` (current
      actor, target Q-nets; truncation bootstraps);
    * ``loss_qvalue = mean_batch sum_k (Q_k(s, a) - y)^2`` (or the configured distance);
    * ``loss_actor = mean(alpha log pi(a~|s) - min_k Q_k(s, a~))`` with the Q-net parameters detached;
    * ``loss_alpha = mean(-log_alpha (log pi(a~|s) + target_entropy))``.

    ``q_prior`` (the warm start ``shaping=q_init``): a frozen :class:`~blend_rl.shaping.baselines.SumQPrior` of
    SAC sub-policies, whose ``add_to`` adds its value at ``(observation, action)`` to every Q-net's output, so the
    critic is ``Q_k = prior + delta_k`` and the nets learn the residual ``delta_k``. It enters the TD target, the
    prediction and the actor loss alike, and the actor's gradient flows through it (it must be differentiable in the
    action). It holds no parameters of this loss: the state dict stays SACLoss's. The prior's ``weight`` scales it
    (``shaping.prior_fade``); at 0 it is not evaluated at all.
    """

    def __init__(self, actor_network, qvalue_network, *, q_prior=None, **kwargs):
        super().__init__(actor_network, qvalue_network, **kwargs)
        if self._version != 2:
            raise ValueError("LeanSACLoss implements SAC v2 (no V-net)")
        self._q_prior = (q_prior,) if q_prior is not None else ()  # a tuple: not registered as a submodule
        # The actor's parameters *are* actor_network_params (shared storage), so its own modules run as they are.
        # obs -> (loc, scale); held in a tuple so that it is not registered twice (the state dict stays SACLoss's)
        parts = actor_parts(actor_network)
        self._actor_net = (parts.net,)
        self._dist_kwargs = dict(parts.distribution_kwargs)  # the TanhNormal's low / high
        # The TanhNormal's affine map tanh -> [low, high], decided once here instead of in every TanhNormal built
        # per update (whose constructor checks high > low and high != 1 on the tensors: a device sync on a GPU).
        device = next(iter(actor_network.parameters())).device
        low = torch.as_tensor(self._dist_kwargs.get("low", -1.0), dtype=torch.float32).to(device)
        high = torch.as_tensor(self._dist_kwargs.get("high", 1.0), dtype=torch.float32).to(device)
        self._affine = bool((high != 1.0).any() or (low != -1.0).any())
        # not persistent: the state dict stays SACLoss's
        self.register_buffer("_act_mid", (high + low) / 2, persistent=False)
        self.register_buffer("_act_half", (high - low) / 2, persistent=False)
        self.register_buffer("_act_log_half", ((high - low) / 2).abs().log(), persistent=False)
        # Q-nets: the template's layer sequence, applied with the stacked parameters (one slice per net).
        template = next(m for m in qvalue_network.modules() if isinstance(m, torch.nn.Sequential))
        prefix = next(name for name, m in qvalue_network.named_modules() if m is template)
        self._q_layers = []  # ("linear" | "norm", weight key, bias key, module) | ("act", module, None, None)
        for name, child in template.named_children():
            base = tuple(f"{prefix}.{name}".split("."))
            if isinstance(child, torch.nn.Linear):
                self._q_layers.append(("linear", (*base, "weight"), (*base, "bias"), child))
            elif isinstance(child, torch.nn.LayerNorm):
                self._q_layers.append(("norm", (*base, "weight"), (*base, "bias"), child))
            elif not list(child.parameters()):
                self._q_layers.append(("act", child, None, None))
            else:
                raise ValueError(f"LeanSACLoss cannot run a Q-net layer {type(child).__name__} with parameters")

    def _q_slices(self, params: TensorDictBase, detach: bool = False) -> list:
        """Per layer of the Q-net template: ``(kind, weights, biases, module)`` with one view per net, or the
        activation module. ``unbind``: one view per net, whose backward stacks the nets' gradients in one op (indexing
        ``[k]`` would write each net's gradient into a zero tensor of the whole stack and add them up). The stacked
        leaves are looked up once per parameter set (they are updated in place: optimiser steps, soft updates,
        ``load_state_dict``), not by key on every call. Views that carry no gradient (``detach``, or parameters
        that do not require one: the targets) are views of that same storage, so they are made once and kept; a
        parameter set whose storage moved (``.to(device)``) is looked up again."""
        cache = self.__dict__.setdefault("_leaf_cache", {})
        key = (id(params), detach)
        hit = cache.get(key)
        if hit is None or hit[0] is not params or hit[1] != hit[2].data_ptr():
            leaves = [
                (kind, params.get(a), params.get(b), m) if kind != "act" else a for kind, a, b, m in self._q_layers
            ]
            first = next(layer[1] for layer in leaves if isinstance(layer, tuple))
            frozen = detach or not first.requires_grad
            views = None
            if frozen:  # no autograd: the same views serve every call
                views = [
                    (layer[0], layer[1].detach().unbind(0), layer[2].detach().unbind(0), layer[3])
                    if isinstance(layer, tuple)
                    else layer
                    for layer in leaves
                ]
            cache[key] = hit = (params, first.data_ptr(), first, leaves, views)
        if hit[4] is not None:
            return hit[4]
        return [
            (layer[0], layer[1].unbind(0), layer[2].unbind(0), layer[3]) if isinstance(layer, tuple) else layer
            for layer in hit[3]
        ]

    def _q_nets(self, params, observation: torch.Tensor, action: torch.Tensor) -> list[torch.Tensor]:
        """Every Q-net's ``(B,)`` value at ``(observation, action)``, without the prior; ``params``: a stacked
        parameter set, or its :meth:`_q_slices`."""
        x0 = torch.cat([observation, action], dim=-1)
        layers = params if isinstance(params, list) else self._q_slices(params)
        out = []
        for k in range(self.num_qvalue_nets):
            x = x0
            for layer in layers:
                if not isinstance(layer, tuple):
                    x = layer(x)
                elif layer[0] == "linear":
                    x = torch.nn.functional.linear(x, layer[1][k], layer[2][k])
                else:
                    x = torch.nn.functional.layer_norm(
                        x, layer[3].normalized_shape, layer[1][k], layer[2][k], layer[3].eps
                    )
            out.append(x.squeeze(-1))
        return out

    def _q_all(self, params, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``(K, B)``: every Q-net's value at ``(observation, action)`` (the prior included); ``params``: a stacked
        parameter set, or its :meth:`_q_slices`."""
        q = torch.stack(self._q_nets(params, observation, action))
        if self._q_prior:  # the same frozen prior under every net
            q = self._q_prior[0].add_to(q, observation, action)
        return q

    def _q_min(self, params, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``(B,)``: ``min_k Q_k`` at ``(observation, action)``, the prior included.

        The same numbers as ``_q_all(...).min(0)[0]``: an elementwise ``torch.minimum`` of the nets (its backward is
        one masked copy per net, where ``stack(...).min(0)`` stacks the nets, gathers the indices and scatters the
        gradient back), and the prior added once after the minimum (``min_k (prior + delta_k) = prior + min_k
        delta_k`` exactly: rounding is monotone)."""
        qs = self._q_nets(params, observation, action)
        q = qs[0]
        for other in qs[1:]:
            q = torch.minimum(q, other)
        if self._q_prior:
            q = self._q_prior[0].add_to(q, observation, action)
        return q

    def _sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action of the TanhNormal policy and its log-probability (as ``SACLoss`` draws it)."""
        loc, scale = self._actor_net[0](observation)
        # TanhNormal.rsample_and_log_prob written out (the same draws, no distribution objects):
        # u = loc + scale * eps, a = mid + half * tanh(u),
        # log pi = sum_d [log N(u; loc, scale) - log|d tanh/du| - log|half|]
        eps = torch.empty_like(loc).normal_()  # torch.distributions' _standard_normal
        u = loc + eps * scale
        # A plain tanh (its backward in C++). TorchRL's safetanh also clamps to +-(1 - resolution), through a Python
        # autograd.Function (its backward runs in Python): that keeps a stored action's atanh finite, but these
        # actions only enter the Q-nets (the log-probability comes from u), where the clamp moves a saturated
        # component (|u| > ~8) by at most 1.2e-7 and costs an op forward and backward per sample.
        action = u.tanh()
        # log N(u; loc, scale) with (u - loc) / scale = eps: Normal.log_prob's -(u - loc)^2 / (2 scale^2) is eps^2 / 2
        # up to rounding, and its gradient (in loc and scale) is 0 in exact arithmetic; eps carries no gradient, so
        # this drops five differentiable ops (and their backward) per sample. Same value to ~1e-7 relative.
        log_normal = -0.5 * eps * eps - scale.log() - LOG_SQRT_2PI
        log_det = 2.0 * (LOG_2 - u - torch.nn.functional.softplus(-2.0 * u))  # D.TanhTransform's
        if self._affine:
            action = self._act_mid + self._act_half * action
            log_det = log_det + self._act_log_half
        return action, log_normal.sum(-1) - log_det.sum(-1)

    def log_prob(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``log pi(action | observation)`` of the TanhNormal actor, per row (behaviour cloning reads this).

        The same numbers as ``actor.get_dist(td).log_prob(action)`` without the tensordict round trip.
        """
        loc, scale = self._actor_net[0](observation)
        return TanhNormal(loc, scale, **self._dist_kwargs).log_prob(action)

    def _critic_loss(self, tensordict: TensorDictBase, alpha: torch.Tensor) -> torch.Tensor:
        """``loss_qvalue``; draws ``a' ~ pi(.|s')`` first, as ``SACLoss`` does."""
        keys = self.tensor_keys
        obs = tensordict.get("observation")
        action = tensordict.get(keys.action)
        nxt = tensordict.get("next")
        next_obs = nxt.get("observation")
        reward = nxt.get(keys.reward).reshape(-1)
        # gamma (1 - terminated) in one op: gamma * 1 and gamma * 0 exactly, as SACLoss's product
        discount = torch.where(nxt.get(keys.terminated).reshape(-1), 0.0, self.value_estimator.gamma)

        with torch.no_grad():  # soft TD(0) target: current actor at s', target Q-nets
            next_action, next_log_prob = self._sample(next_obs)
            next_q = self._q_min(self.target_qvalue_network_params, next_obs, next_action)
            target = reward + discount * (next_q - alpha * next_log_prob)
        # sum_k mean_batch distance(Q_k, y): SACLoss's mean_batch sum_k (the same number up to rounding), as one
        # reduced loss op per net instead of a stack, an expand, an unreduced loss and two reductions
        distance = LOSS_REDUCED[self.loss_function]
        if self._q_prior:
            preds = self._q_all(self.qvalue_network_params, obs, action).unbind(0)
        else:
            preds = self._q_nets(self.qvalue_network_params, obs, action)
        loss_qvalue = distance(preds[0], target)
        for pred in preds[1:]:
            loss_qvalue = loss_qvalue + distance(pred, target)
        return loss_qvalue

    def critic_loss(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Only ``loss_qvalue`` (the same number as :meth:`forward`'s for the same seed).

        For updates that train the critic alone, such as the demonstration pre-training (critic loss + behaviour
        cloning): :meth:`forward` would also run the actor loss's actor sample and twin Q-net forward, ~a third of
        the forward work, only for the sum to drop it.
        """
        return TensorDict({"loss_qvalue": self._critic_loss(tensordict, self._alpha)}, [])

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        alpha = self._alpha  # one exp (and clamp) per update, shared by the target and the actor loss
        loss_qvalue = self._critic_loss(tensordict, alpha)
        obs = tensordict.get("observation")
        new_action, log_prob = self._sample(obs)
        # the critic's parameters detached (SACLoss: _cached_detached_qvalue_params): no gradient to the critic
        min_q = self._q_min(self._q_slices(self.qvalue_network_params, detach=True), obs, new_action)
        loss_actor = (alpha * log_prob - min_q).mean()
        # SACLoss's mean_batch(-log_alpha (log pi + target_entropy)) and -mean_batch(log pi) from one batch mean (the
        # alpha loss is linear in log pi: the same number up to rounding)
        mean_log_prob = log_prob.detach().mean()
        loss_alpha = self._alpha_loss(mean_log_prob)
        # No TD error written back into the batch (SACLoss's td_error): it only feeds prioritized replay, which the
        # loop refuses (algo.prioritized=true), and the batch is the LeanSampler's preallocated one.
        return TensorDict(
            {
                "loss_actor": loss_actor,
                "loss_qvalue": loss_qvalue,
                "loss_alpha": loss_alpha,
                "alpha": alpha,
                "entropy": -mean_log_prob,
            },
            [],
        )


class BoltzmannPolicy(TensorDictModuleBase):
    """Acts with ``softmax(Q(s, .) / temperature)``; greedy (argmax) under a deterministic exploration type.

    Collectors run policies under ``ExplorationType.RANDOM`` (sampling); evaluation sets ``DETERMINISTIC``. Draws
    come from torch's global generator, so a seeded run is reproducible. ``q_prior`` (the warm start
    ``shaping=q_init``): a frozen :class:`~blend_rl.shaping.baselines.SumQPrior` whose ``add_to`` adds its
    ``(..., A)`` values to the net's Q-values.
    """

    def __init__(
        self, qvalue_network: TensorDictModule, temperature: float, action_key: NestedKey = "action", q_prior=None
    ):
        super().__init__()
        if temperature <= 0:
            raise ValueError(f"explore_temperature must be > 0 (got {temperature})")
        self.qvalue_network = qvalue_network
        self.temperature = float(temperature)
        self.in_keys = list(qvalue_network.in_keys)
        self.out_keys = [action_key]
        self._q_prior = (q_prior,) if q_prior is not None else ()

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        q = self.qvalue_network(tensordict.select(*self.in_keys)).get("action_value")
        if self._q_prior:
            q = self._q_prior[0].add_to(q, tensordict.get(self.in_keys[0]))
        if exploration_type() in DETERMINISTIC_TYPES:
            action = q.argmax(-1)
        else:
            probs = torch.softmax(q / self.temperature, dim=-1)
            action = torch.multinomial(probs.reshape(-1, q.shape[-1]), 1).reshape(q.shape[:-1])
        tensordict.set(self.out_keys[0], action)
        return tensordict


# --------------------------------------------------------------------------------------------------- algorithms


@dataclass
class Algorithm:
    """What one algorithm contributes to the loop (see the module docstring)."""

    name: str
    loss: LossModule
    policy: TensorDictModuleBase
    optimizers: dict[str, torch.optim.Optimizer]
    target_updater: SoftUpdate
    q_prior: object = None  # the frozen warm-start Q (shaping=q_init), saved into policy.pt with the critic

    def alpha(self) -> float:
        """Current entropy temperature."""
        if isinstance(self.loss, SACLoss):
            return float(self.loss.log_alpha.detach().exp())
        return float(self.loss.alpha)


class ForeachSoftUpdate(SoftUpdate):
    """TorchRL's ``SoftUpdate`` (``target.lerp_(source, 1 - eps)`` per parameter) as one ``torch._foreach_lerp_``
    over all target parameters: the same numbers, one kernel launch per update instead of one per tensor and no
    tensordict traversal. The source / target lists are collected at the first step; ``load_state_dict`` of the
    loss copies into those same tensors, so they stay valid after a resume."""

    _pairs: tuple[list[torch.Tensor], list[torch.Tensor]] | None = None

    def step(self) -> None:
        if not self.initialized:
            raise RuntimeError(f"{type(self).__name__} must be initialized (init_()) before calling step()")
        if self._pairs is None:
            sources, targets = [], []
            for key, param in self._sources.items(True, True):
                target = self._targets.get(("target_" + key[0], *key[1:]))
                if target.requires_grad:
                    raise RuntimeError("the target parameter is part of a graph.")
                sources.append(param.data)
                targets.append(target.data)
            self._pairs = (sources, targets)
        torch._foreach_lerp_(self._pairs[1], self._pairs[0], 1 - self.eps)


def _adam_kwargs(algo_cfg: DictConfig) -> dict:
    """:data:`ADAM_KWARGS`, plus ``capturable`` (step count on the device) when ``algo.cudagraphs`` captures the
    optimiser steps in a CUDA graph."""
    return {**ADAM_KWARGS, "capturable": True} if algo_cfg.get("cudagraphs", False) else dict(ADAM_KWARGS)


def _check_common(algo_cfg: DictConfig) -> None:
    if algo_cfg.prioritized:
        raise ValueError(
            "algo.prioritized=true is unavailable: TorchRL's prioritized replay needs its C++ extension, "
            "which does not load with this torch build. Use algo.prioritized=false (uniform replay)."
        )
    if algo_cfg.loss_function not in LOSS_FUNCTIONS:
        raise ValueError(f"unknown algo.loss_function {algo_cfg.loss_function!r}; choose from {list(LOSS_FUNCTIONS)}")
    if not 0.0 < algo_cfg.tau <= 1.0:
        raise ValueError(f"algo.tau must be in (0, 1] (got {algo_cfg.tau})")


def _zero_output_layer(module: torch.nn.Module) -> None:
    """Zero the last Linear layer, so that ``prior + net`` starts at the prior exactly (a warm start).

    Draws no random numbers (the weights were drawn already), so a warm-started learner draws the same random
    numbers as the unshaped learner of its seed. Its gradient is not zero (it is ``(Q - y) h``), so the net learns.
    """
    last = [m for m in module.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()


def make_sac(algo_cfg: DictConfig, sig: dict, device: torch.device, q_prior=None) -> Algorithm:
    """TorchRL ``SACLoss`` with TanhNormal actor, ``num_qvalue_nets`` Q-nets, fixed or learned temperature.

    ``q_prior``: the warm start (see :class:`LeanSACLoss`); the Q-nets' output layers start at zero.
    """
    if sig["action_kind"] != "continuous":
        raise ValueError(
            "algo=sac needs a continuous action space; for a discrete env (env=taxi_onehot) use algo=soft_q"
        )
    check_finite_bounds(sig)
    actor = make_actor(sig, algo_cfg.hidden, algo_cfg.activation).to(device)
    qvalue = make_qvalue(sig, algo_cfg.hidden, algo_cfg.activation, bool(algo_cfg.get("critic_layer_norm", False))).to(
        device
    )
    if q_prior is not None:
        _zero_output_layer(qvalue)  # SACLoss copies this net's weights to each of its Q-nets and targets
    loss = LeanSACLoss(
        actor,
        qvalue,
        q_prior=q_prior,
        num_qvalue_nets=int(algo_cfg.num_qvalue_nets),
        loss_function=algo_cfg.loss_function,
        alpha_init=float(algo_cfg.alpha),
        min_alpha=algo_cfg.min_alpha,
        fixed_alpha=not algo_cfg.learn_alpha,
        deactivate_vmap=SAC_DEACTIVATE_VMAP,
        action_spec=action_box(sig).to(device),
        target_entropy="auto" if algo_cfg.target_entropy is None else float(algo_cfg.target_entropy),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=float(algo_cfg.gamma))
    adam = _adam_kwargs(algo_cfg)
    optimizers = {
        "actor": torch.optim.Adam(list(loss.actor_network_params.values(True, True)), lr=algo_cfg.actor_lr, **adam),
        "critic": torch.optim.Adam(list(loss.qvalue_network_params.values(True, True)), lr=algo_cfg.critic_lr, **adam),
    }
    if algo_cfg.learn_alpha:
        optimizers["alpha"] = torch.optim.Adam([loss.log_alpha], lr=algo_cfg.alpha_lr, **adam)
    return Algorithm("sac", loss, actor, optimizers, ForeachSoftUpdate(loss, tau=float(algo_cfg.tau)), q_prior)


def make_soft_q(algo_cfg: DictConfig, sig: dict, device: torch.device, q_prior=None) -> Algorithm:
    """:class:`SoftQLoss` with an MLP Q-net and a Boltzmann behaviour policy at ``explore_temperature``.

    ``q_prior``: the warm start (see :class:`SoftQLoss`); the net's output layer starts at zero.
    """
    if sig["action_kind"] != "discrete":
        raise ValueError("algo=soft_q needs a discrete action space; for a continuous env use algo=sac")
    qnet = make_discrete_q(sig, algo_cfg.hidden, algo_cfg.activation).to(device)
    if q_prior is not None:
        _zero_output_layer(qnet)
    loss = SoftQLoss(
        qnet,
        alpha=float(algo_cfg.alpha),
        gamma=float(algo_cfg.gamma),
        loss_function=algo_cfg.loss_function,
        q_prior=q_prior,
    )
    temperature = algo_cfg.alpha if algo_cfg.explore_temperature is None else algo_cfg.explore_temperature
    optimizers = {
        "qvalue": torch.optim.Adam(
            list(loss.qvalue_network_params.values(True, True)), lr=algo_cfg.lr, **_adam_kwargs(algo_cfg)
        )
    }
    return Algorithm(
        "soft_q",
        loss,
        BoltzmannPolicy(qnet, float(temperature), q_prior=q_prior),
        optimizers,
        ForeachSoftUpdate(loss, tau=float(algo_cfg.tau)),
        q_prior,
    )


ALGORITHMS = {"sac": make_sac, "soft_q": make_soft_q}


def make_algorithm(algo_cfg: DictConfig, sig: dict, device: str | torch.device = "cpu", q_prior=None) -> Algorithm:
    """The :class:`Algorithm` named by ``algo.name`` for an env with signature ``sig`` (modules on ``device``).

    ``q_prior``: a frozen Q-function added to the critic's output (the warm start ``shaping=q_init``, built by
    :func:`blend_rl.shaping.factory.make_q_prior`), or None.
    """
    if algo_cfg.name not in ALGORITHMS:
        raise ValueError(f"algo.name={algo_cfg.name!r} has no neural loss; neural runs take algo=sac or algo=soft_q")
    _check_common(algo_cfg)
    return ALGORITHMS[algo_cfg.name](algo_cfg, sig, torch.device(device), q_prior)
