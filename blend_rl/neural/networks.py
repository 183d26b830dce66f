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
