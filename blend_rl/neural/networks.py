"""MLP actor and Q-networks, as TensorDict modules that TorchRL's losses and collectors consume.

* :func:`make_actor`: ``observation -> (loc, scale) -> TanhNormal -> action`` in the env's action box
  (``ProbabilisticActor``); under ``ExplorationType.DETERMINISTIC`` it returns the distribution's deterministic
  action, which is what evaluation uses;
* :func:`make_qvalue`: ``(observation, action) -> state_action_value`` (one Q-net; ``SACLoss`` makes the ensemble);
* :func:`make_discrete_q`: ``observation -> action_value`` of shape ``(..., A)`` for soft Q-learning.

The architecture is fully described by ``(hidden, activation)`` and the env signature, which is what
``policy.pt`` stores so that :func:`blend_rl.neural.saved_policy.load_policy` can rebuild the same modules.
:func:`actor_parts` is the one place that knows how the actor's modules nest.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP, NormalParamExtractor, ProbabilisticActor, TanhNormal, ValueOperator

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


def activation_class(name: str) -> type[nn.Module]:
    if name not in ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; choose from {sorted(ACTIVATIONS)}")
    return ACTIVATIONS[name]


def mlp(in_features: int, out_features: int, hidden: Sequence[int], activation: str, layer_norm: bool = False) -> MLP:
    """Linear -> [LayerNorm] -> activation per hidden layer, then a Linear output layer."""
    extra = (
        {"norm_class": nn.LayerNorm, "norm_kwargs": [{"normalized_shape": int(h)} for h in hidden]}
        if layer_norm
        else {}
    )
    return MLP(
        in_features=in_features,
        out_features=out_features,
        num_cells=[int(h) for h in hidden],
        activation_class=activation_class(activation),
        **extra,
    )


def action_box(sig: dict) -> Bounded:
    """The continuous action spec of an env signature (see :func:`blend_rl.neural.envs.env_signature`)."""
    low = torch.tensor(sig["action_low"], dtype=torch.float32)
    high = torch.tensor(sig["action_high"], dtype=torch.float32)
    return Bounded(low, high, (int(sig["action_dim"]),), dtype=torch.float32)


def make_actor(sig: dict, hidden: Sequence[int], activation: str) -> ProbabilisticActor:
    """Gaussian policy squashed by tanh into the action box; the net outputs ``loc`` and a softplus ``scale``."""
    n_obs, n_act = sig["observation_dim"], sig["action_dim"]
    box = action_box(sig)
    net = nn.Sequential(mlp(n_obs, 2 * n_act, hidden, activation), NormalParamExtractor())
    module = TensorDictModule(net, in_keys=[sig["observation_key"]], out_keys=["loc", "scale"])
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        spec=box,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": box.space.low, "high": box.space.high},
        return_log_prob=False,
    )


class ActorParts(NamedTuple):
    """The modules of a :func:`make_actor` actor: ``net = Sequential(mlp, param_extractor)`` maps an observation to
    ``(loc, scale)``; ``distribution_kwargs`` are the ``TanhNormal``'s ``low`` / ``high``."""

    net: nn.Sequential
    mlp: nn.Module
    param_extractor: nn.Module
    distribution_kwargs: dict


def actor_parts(actor: ProbabilisticActor) -> ActorParts:
    """The parts of an actor built by :func:`make_actor` (the losses' and the fused potential's way in, instead of
    reaching into ``actor.module[0].module``)."""
    net = actor.module[0].module
    return ActorParts(net, net[0], net[1], dict(actor.module[-1].distribution_kwargs))


class StateActionMLP(nn.Module):
    """``Q(s, a)``: an MLP on the concatenation of observation and action."""

    def __init__(self, n_obs: int, n_act: int, hidden: Sequence[int], activation: str, layer_norm: bool = False):
        super().__init__()
        self.mlp = mlp(n_obs + n_act, 1, hidden, activation, layer_norm)

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([observation, action], dim=-1))


def make_qvalue(sig: dict, hidden: Sequence[int], activation: str, layer_norm: bool = False) -> ValueOperator:
    """One Q-net; ``layer_norm`` normalises each hidden layer (bounds the extrapolation to actions never taken,
    which keeps a critic pre-trained on demonstrations from over-estimating the actor's first moves; Ball et al.
    2023, RLPD)."""
    net = StateActionMLP(sig["observation_dim"], sig["action_dim"], hidden, activation, layer_norm)
    return ValueOperator(net, in_keys=[sig["observation_key"], "action"], out_keys=["state_action_value"])


def make_discrete_q(sig: dict, hidden: Sequence[int], activation: str) -> TensorDictModule:
    net = mlp(sig["observation_dim"], sig["n_actions"], hidden, activation)
    return TensorDictModule(net, in_keys=[sig["observation_key"]], out_keys=["action_value"])


class SuccessorCritics(nn.Module):
    """The successor critics of one sub-policy: ``C`` cumulant critics ``Psi_j`` and the entropy critic ``H``
    (fitted by :func:`blend_rl.neural.gpi.fit_successor_critics`; ``Q^{pi}_r = sum_j Psi_j + H``).

    Discrete actions: each net maps ``obs -> (A,)``; continuous: ``(obs, action) -> (1,)``. ``alpha`` is the
    sub-policy's temperature (what its entropy term was learned at), kept for reference. :meth:`payload` /
    :meth:`from_payload`: the plain dict ``policy.pt`` carries for a ``gpi_init`` learner (its critic prior).
    """

    def __init__(
        self,
        signature: dict,
        n_cumulants: int,
        hidden: Sequence[int] = (64, 64),
        activation: str = "relu",
        alpha: float = 0.0,
    ):
        super().__init__()
        if n_cumulants < 1:
            raise ValueError(f"SuccessorCritics needs at least one cumulant (sub-reward), got {n_cumulants}")
        self.discrete = signature["action_kind"] == "discrete"
        n_obs = int(signature["observation_dim"])
        n_in = n_obs if self.discrete else n_obs + int(signature["action_dim"])
        n_out = int(signature["n_actions"]) if self.discrete else 1
        self.n_cumulants, self.alpha = int(n_cumulants), float(alpha)
        self.signature, self.hidden, self.activation = dict(signature), [int(h) for h in hidden], str(activation)
        self.nets = nn.ModuleList(mlp(n_in, n_out, hidden, activation) for _ in range(n_cumulants + 1))

    def all_actions(self, obs: torch.Tensor) -> torch.Tensor:
        """Discrete: ``(C + 1, ..., A)`` (``Psi_1 .. Psi_C``, then ``H``) for every action."""
        if not self.discrete:
            raise ValueError("all_actions needs discrete-action critics; use forward(obs, action)")
        return torch.stack([net(obs) for net in self.nets])

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``(C + 1, ...)`` at ``(obs, action)`` (discrete: ``action`` are indices of shape ``obs.shape[:-1]``)."""
        if self.discrete:
            q = self.all_actions(obs)
            index = action.long().reshape(1, *action.shape, 1).expand(q.shape[0], *action.shape, 1)
            return q.gather(-1, index).squeeze(-1)
        obs = obs.expand(*action.shape[:-1], obs.shape[-1])
        x = torch.cat([obs, action], dim=-1)
        return torch.stack([net(x) for net in self.nets]).squeeze(-1)

    @staticmethod
    def combine(values: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
        """``sum_j w_j Psi_j + H`` over the leading dimension of ``values`` (``(C + 1, ...)``; weights default 1)."""
        psi, h = values[:-1], values[-1]
        if weights is None:
            return psi.sum(0) + h
        w = weights.to(psi.dtype).reshape(-1, *([1] * (psi.dim() - 1)))
        return (w * psi).sum(0) + h

    def task_q(self, obs: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        """``Q^{pi}_r`` with gradients to ``obs`` and ``action`` (the weights stay as they are): what a critic
        built on it (``shaping=gpi_init``) needs for its actor's gradient. Shapes as :meth:`task_value`."""
        return self.combine(self.all_actions(obs) if action is None else self(obs, action))

    @torch.no_grad()
    def task_value(
        self, obs: torch.Tensor, action: torch.Tensor | None = None, weights: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``Q^{pi}_r``: discrete, ``action=None``: ``(..., A)``; otherwise ``(...)`` at ``action``."""
        if action is None:
            return self.combine(self.all_actions(obs), weights)
        return self.combine(self(obs, action), weights)

    def payload(self) -> dict:
        """A plain dict of tensors and primitive values (``torch.load(..., weights_only=True)`` reads it)."""
        return {
            "signature": dict(self.signature),
            "n_cumulants": self.n_cumulants,
            "hidden": list(self.hidden),
            "activation": self.activation,
            "alpha": self.alpha,
            "state": {k: v.detach().cpu().clone() for k, v in self.state_dict().items()},
        }

    @classmethod
    def from_payload(cls, data: dict, device: str | torch.device = "cpu") -> SuccessorCritics:
        """The frozen critics of a :meth:`payload` (eval mode, no gradients to the weights), on ``device``.

        Builds the modules under ``fork_rng``: their initial weights (overwritten) draw no numbers of the run."""
        with torch.random.fork_rng(devices=[]):
            critics = cls(
                data["signature"], int(data["n_cumulants"]), data["hidden"], data["activation"], data["alpha"]
            )
        critics.load_state_dict(data["state"])
        return critics.to(device).eval().requires_grad_(False)
