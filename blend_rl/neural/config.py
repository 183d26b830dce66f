"""Structured-config schemas of the neural groups, registered by :func:`register_neural_configs`.

Like :mod:`blend_rl.config`, every YAML file of these groups starts from one of the schemas below
(``defaults: [/schema/<group>@_here_: <name>]``), so a misspelt key or a wrongly typed value fails when the config
is composed. Each key's default and comment live in the dataclass below (``#:`` lines), as in :mod:`blend_rl.config`.

The neural runs also need three top-level keys that the tabular schema does not have: ``collector``,
``checkpoint`` (both config groups, chosen by ``experiment=sac_gym``) and ``resume`` (a run folder to continue).
:func:`register_neural_configs` therefore re-registers ``base_config`` as :class:`blend_rl.config.Config` extended
by those keys; everything else about the root schema stays as it is.

This module does not import :mod:`blend_rl.config` at import time, so ``blend_rl/config.py`` may import it at its
top without an import cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

# ---------------------------------------------------------------------------------------------------------- envs


@dataclass
class GymEnvConfig:
    """A gymnasium env (e.g. MuJoCo) whose ``info`` reports reward terms that sum to its reward."""

    #: label of this env in metrics.json and reports
    name: str = "halfcheetah"
    #: env builder: gym (any gymnasium id whose info reports the reward terms)
    kind: str = "gym"
    #: gymnasium env id
    id: str = "HalfCheetah-v5"
    #: episode step limit (truncation, bootstrapped); null = gymnasium's own (HalfCheetah 1000, Pusher 100)
    time_limit: int | None = None
    #: extra gymnasium.make keyword arguments, e.g. {ctrl_cost_weight: 0.1} (HalfCheetah), {reward_near_weight: 0.5}
    #: (Pusher)
    make_kwargs: dict[str, Any] = field(default_factory=dict)
    #: info keys that are reward terms; they must sum to the env reward
    terms: list[str] = field(default_factory=lambda: ["reward_forward", "reward_ctrl"])
    # Empty here on purpose: YAML dicts merge into defaults, so each env file spells out its whole split.
    #: sub-reward name -> {reward term: weight}; the groups must sum to the full reward
    subrewards: dict[str, dict[str, float]] = field(default_factory=dict)
    #: train on this sub-reward instead (null = the full reward; zero = the zero reward)
    subreward: str | None = None


@dataclass
class TaxiOneHotEnvConfig:
    """Taxi-v4 with the wall penalty (as ``env=taxi``), observed as a one-hot vector, for neural soft Q-learning."""

    #: label of this env in metrics.json and reports
    name: str = "taxi_onehot"
    #: env builder: Taxi through TorchRL, one-hot observation, integer actions
    kind: str = "taxi_onehot"
    #: probability a move goes as intended; < 1 turns on Taxi-v4 is_rainy (lateral slips)
    rainy_probability: float = 1.0
    #: reward added when a move leaves the taxi where it was (wall or grid edge)
    wall_penalty: float = -100.0
    #: episode step limit: truncation, bootstrapped by learners, not a terminal state
    time_limit: int = 200
    #: sub-reward name -> {reward term: weight}; the groups must sum to the full reward
    subrewards: dict[str, dict[str, float]] = field(default_factory=dict)
    #: train on this sub-reward instead (null = the full reward; zero = the zero reward)
    subreward: str | None = None


# ---------------------------------------------------------------------------------------------------- algorithms


@dataclass
class OffPolicyConfig:
    """Keys shared by every algorithm of the off-policy loop (budgets, replay, evaluation, networks)."""

    #: algorithm label in metrics.json (and the loss module the loop builds)
    name: str = "sac"
    #: entropy temperature: fixed value, or the initial one when learn_alpha is true
    alpha: float = 0.2
    #: discount factor
    gamma: float = 0.99
    #: env frames (steps) of the whole run: the x-axis of every curve
    frames: int = 100_000
    #: blend experiments: frames of each sub-policy (null = frames; reported, never counted)
    subpolicy_frames: int | None = None
    #: blend experiments: each env.subrewards sub-policy imitates <this>_<name>.npz instead of demos
    #: (data/drum/planner_demos: planner_demos_snare.npz ...); null = demos for all
    subpolicy_demos: str | None = None
    #: first frames drawn uniformly from the action space (no updates before them)
    init_random_frames: int = 5_000
    #: transitions per gradient update
    batch_size: int = 256
    #: replay capacity in transitions (allocated up to min(buffer_size, frames))
    buffer_size: int = 1_000_000
    #: update-to-data ratio: gradient updates per collected frame
    utd_ratio: float = 1.0
    #: target-network Polyak rate: target <- (1 - tau) target + tau online
    tau: float = 0.005
    #: hidden layer widths of the actor and of each Q-net
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    #: hidden activation: relu | tanh | elu
    activation: str = "relu"
    #: critic regression loss: l2 | l1 | smooth_l1
    loss_function: str = "l2"
    #: clip each optimiser's gradient norm to this value (null = no clipping)
    grad_clip: float | None = None
    #: prioritized replay: unavailable here (TorchRL's C++ extension does not load)
    prioritized: bool = False
    #: frames between deterministic evaluations on the separate eval env
    eval_every: int = 10_000
    #: episodes per evaluation (mean return is logged)
    eval_episodes: int = 5
    #: frames between train/ and time/ scalars (losses averaged over the interval)
    log_every: int = 1_000
    #: demonstration file replayed into a second buffer (drum kit: python -m blend_rl.drum.planner_demonstrations)
    demos: str | None = None
    #: use only the first N demonstrations of the file (quick runs, tests); null = all
    demo_limit: int | None = None
    #: share of every batch drawn from the demonstrations (when demos is set)
    demo_ratio: float = 0.25
    #: updates on demonstrations before the first frame: critic loss + behaviour cloning (SAC)
    pretrain_updates: int = 0
    #: pre-training updates between pretrain/ scalars (TensorBoard x-axis: updates)
    pretrain_log_every: int = 1_000
    #: online: + bc_weight * behaviour-cloning loss on the demonstration rows of every batch
    bc_weight: float = 0.0
    #: torch.compile the loss (forward and backward) of every update; off by default (not measured on a GPU here; on the
    #: CPU it only adds compile time)
    compile: bool = False
    #: torch.compile mode (null = torch's default; reduce-overhead, max-autotune, ...)
    compile_mode: str | None = None
    #: capture the whole update (loss, backward, Adam, target update) as a CUDA graph (tensordict's CudaGraphModule);
    #: needs device=cuda; the finite-loss check then runs after the update is applied; off by default (not measured on a
    #: GPU here)
    cudagraphs: bool = False


@dataclass
class SACConfig(OffPolicyConfig):
    """Soft actor-critic: :class:`OffPolicyConfig` plus the temperature, twin Q-nets and the three learning rates.

    A field declared again without a ``#:`` comment only changes its default; its comment is
    :class:`OffPolicyConfig`'s (:func:`blend_rl.config.schema_comments` reads the bases).
    """

    #: false = fixed temperature (keeps sub-policy soft values MaxEnt-consistent)
    learn_alpha: bool = False
    #: entropy target of the learned temperature; null = -(action dimensions)
    target_entropy: float | None = None
    #: floor of the learned temperature (null = none)
    min_alpha: float | None = None
    #: Q-nets whose minimum is the critic (clipped double-Q)
    num_qvalue_nets: int = 2
    #: LayerNorm after each hidden layer of the Q-nets (curbs over-estimation off the data, e.g. after pre-training on
    #: demonstrations; RLPD, Ball et al. 2023)
    critic_layer_norm: bool = False
    #: Adam learning rate of the actor
    actor_lr: float = 3e-4
    #: Adam learning rate of the Q-nets
    critic_lr: float = 3e-4
    #: Adam learning rate of log(alpha) (when learn_alpha)
    alpha_lr: float = 3e-4


@dataclass
class SoftQConfig(OffPolicyConfig):
    """Neural soft Q-learning: the keys whose value or meaning differs from :class:`OffPolicyConfig`'s, and its own.

    A field declared again without a ``#:`` comment only changes its default (its comment is the base's); one with a
    comment also means something else here.
    """

    name: str = "soft_q"
    #: entropy temperature of the soft Bellman target alpha * logsumexp(Q / alpha)
    alpha: float = 0.1
    init_random_frames: int = 2_000
    batch_size: int = 128
    buffer_size: int = 100_000
    utd_ratio: float = 0.25
    tau: float = 0.01
    #: hidden layer widths of the Q-net
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    #: TD regression loss: l2 | l1 | smooth_l1
    loss_function: str = "l2"
    #: clip the gradient norm to this value (null = no clipping)
    grad_clip: float | None = 10.0
    #: frames between deterministic (greedy) evaluations on the separate eval env
    eval_every: int = 5_000
    eval_episodes: int = 10
    #: Adam learning rate of the Q-net
    lr: float = 1e-3
    #: Boltzmann temperature of the behaviour policy; null = alpha (MaxEnt-consistent)
    explore_temperature: float | None = None


# ----------------------------------------------------------------------------------------- collector, checkpoint


@dataclass
class CollectorConfig:
    #: env worker processes; > 1 uses TorchRL MultiSyncCollector (not bitwise reproducible); backend=distributed /
    #: ray: collector nodes / remote workers (one env each), seeded seed + i
    num_workers: int = 1
    #: frames collected between two rounds of updates (and of checks for eval/checkpoint), over all workers together
    #: (a multiple of num_workers)
    frames_per_batch: int = 50
    #: local: in this process (1 worker) or MultiSyncCollector worker processes | distributed: nodes joined over
    #: torch.distributed (conf/collector/distributed.yaml) | ray: Ray actors (conf/collector/ray.yaml)
    backend: str = "local"
    #: backend=distributed: mp: local processes | submitit: one Slurm job per node (needs the cluster extra)
    launcher: str = "mp"
    #: backend=distributed: rendezvous port on this host; null = a free one (parallel sweep jobs do not collide)
    tcp_port: int | None = None
    #: launcher=submitit: submitit parameters, e.g. {partition: cpu, timeout_min: 60, cpus_per_task: 1}
    slurm: dict[str, Any] = field(default_factory=dict)
    #: backend=ray: ray.init arguments: {} = a local instance (or the cluster in RAY_ADDRESS); {address: auto} = this
    #: node's cluster; inside a Ray launcher job Ray is running already and is reused
    ray: dict[str, Any] = field(default_factory=dict)


@dataclass
class CheckpointConfig:
    #: frames between checkpoints (0 = only at the end and on SIGTERM)
    every: int = 10_000
    #: demonstration pre-training updates between checkpoints (0 = none until the first frames)
    pretrain_every: int = 5_000
    #: newest checkpoints kept; older ones are deleted after each new one is complete
    keep: int = 3
    #: also save the replay buffer (no empty-buffer restart; ~200 B per stored frame on MuJoCo)
    save_buffer: bool = False


def _extended_root_schema():
    """:class:`blend_rl.config.Config` plus the top-level keys of neural runs (imported late: no import cycle)."""
    from blend_rl.config import Config

    @dataclass
    class NeuralRootConfig(Config):
        # Any (not the dataclasses above): the group files carry their own schema, and a tabular run leaves both null.
        collector: Any = None
        checkpoint: Any = None
        #: a run folder to continue, with its own saved config (only the budget may change): a neural run from its
        #: latest checkpoint (the run goes on in that folder); a blend experiment reuses its finished nested runs and
        #: resumes the interrupted one
        resume: Optional[str] = None  # noqa: UP045 (a runtime type for OmegaConf)

    return NeuralRootConfig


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
