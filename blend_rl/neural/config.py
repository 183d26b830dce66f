"""Structured-config schemas of the neural groups, registered by :func:`register_neural_configs`.

Like :mod:`blend_rl.config`, every YAML file of these groups starts from one of the schemas below
(``defaults: [/schema/<group>@_here_: <name>]``), so a misspelt key or a wrongly typed value fails when the config
is composed. The comments documenting each key live beside the key in the YAML files under ``conf/``.

The neural runs also need three top-level keys that the tabular schema does not have: ``collector``,
``checkpoint`` (both config groups, chosen by ``experiment=sac_gym``) and ``resume`` (a run folder to continue).
:func:`register_neural_configs` therefore re-registers ``base_config`` as :class:`blend_rl.config.Config` extended
by those keys; everything else about the root schema stays as it is.

This module does not import :mod:`blend_rl.config` at import time, so ``blend_rl/config.py`` may import it at its
top without an import cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, field, make_dataclass
from typing import Any, Optional

# ---------------------------------------------------------------------------------------------------------- envs


@dataclass
class GymEnvConfig:
    """A gymnasium env (e.g. MuJoCo) whose ``info`` reports reward terms that sum to its reward."""

    name: str = "halfcheetah"
    kind: str = "gym"
    id: str = "HalfCheetah-v5"
    time_limit: int | None = None
    make_kwargs: dict[str, Any] = field(default_factory=dict)
    terms: list[str] = field(default_factory=list)
    # Empty here on purpose: YAML dicts merge into defaults, so each env file spells out its whole split.
    subrewards: dict[str, dict[str, float]] = field(default_factory=dict)
    subreward: str | None = None


@dataclass
class TaxiOneHotEnvConfig:
    """Taxi-v4 with the wall penalty (as ``env=taxi``), observed as a one-hot vector, for neural soft Q-learning."""

    name: str = "taxi_onehot"
    kind: str = "taxi_onehot"
    rainy_probability: float = 1.0
    wall_penalty: float = -100.0
    time_limit: int = 200
    subrewards: dict[str, dict[str, float]] = field(default_factory=dict)
    subreward: str | None = None


# ---------------------------------------------------------------------------------------------------- algorithms


@dataclass
class OffPolicyConfig:
    """Keys shared by every algorithm of the off-policy loop (budgets, replay, evaluation, networks)."""

    name: str = "sac"
    alpha: float = 0.2
    gamma: float = 0.99
    frames: int = 100_000
    subpolicy_frames: int | None = None
    subpolicy_demos: str | None = None
    init_random_frames: int = 5_000
    batch_size: int = 256
    buffer_size: int = 1_000_000
    utd_ratio: float = 1.0
    tau: float = 0.005
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    activation: str = "relu"
    loss_function: str = "l2"
    grad_clip: float | None = None
    prioritized: bool = False
    eval_every: int = 10_000
    eval_episodes: int = 5
    log_every: int = 1_000
    demos: str | None = None
    demo_limit: int | None = None
    demo_ratio: float = 0.25
    pretrain_updates: int = 0
    pretrain_log_every: int = 1_000
    bc_weight: float = 0.0
    compile: bool = False
    compile_mode: str | None = None
    cudagraphs: bool = False


@dataclass
class SACConfig(OffPolicyConfig):
    name: str = "sac"
    learn_alpha: bool = False
    target_entropy: float | None = None
    min_alpha: float | None = None
    num_qvalue_nets: int = 2
    critic_layer_norm: bool = False
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4


@dataclass
class SoftQConfig(OffPolicyConfig):
    name: str = "soft_q"
    lr: float = 3e-4
    explore_temperature: float | None = None


# ----------------------------------------------------------------------------------------- collector, checkpoint


@dataclass
class CollectorConfig:
    num_workers: int = 1
    frames_per_batch: int = 50
    backend: str = "local"
    launcher: str = "mp"
    tcp_port: int | None = None
    slurm: dict[str, Any] = field(default_factory=dict)
    ray: dict[str, Any] = field(default_factory=dict)  # backend=ray: ray.init arguments (conf/collector/ray.yaml)


@dataclass
class CheckpointConfig:
    every: int = 10_000
    pretrain_every: int = 5_000
    keep: int = 3
    save_buffer: bool = False


def _extended_root_schema():
    """:class:`blend_rl.config.Config` plus the top-level keys of neural runs (imported late: no import cycle)."""
    from blend_rl.config import Config

    return make_dataclass(
        "NeuralRootConfig",
        [
            # Any (not the dataclasses above): the group files carry their own schema, and a tabular run leaves
            # both null.
            ("collector", Any, field(default=None)),
            ("checkpoint", Any, field(default=None)),
            ("resume", Optional[str], field(default=None)),  # noqa: UP045 (a runtime type for OmegaConf)
        ],
        bases=(Config,),
    )


def register_neural_configs(cs) -> None:
    """Register the neural schemas in the ConfigStore ``cs`` (call it after ``base_config`` is stored).

    Groups: ``schema/env`` (``gym``, ``taxi_onehot``), ``schema/algo`` (``sac``, ``soft_q``), ``schema/collector``
    and ``schema/checkpoint``; and ``base_config`` again, extended by ``collector``, ``checkpoint`` and ``resume``.
    """
    cs.store(name="base_config", node=_extended_root_schema())
    cs.store(group="schema/env", name="gym", node=GymEnvConfig)
    cs.store(group="schema/env", name="taxi_onehot", node=TaxiOneHotEnvConfig)
    cs.store(group="schema/algo", name="sac", node=SACConfig)
    cs.store(group="schema/algo", name="soft_q", node=SoftQConfig)
    cs.store(group="schema/collector", name="collector", node=CollectorConfig)
    cs.store(group="schema/checkpoint", name="checkpoint", node=CheckpointConfig)
