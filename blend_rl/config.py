"""Structured config schemas, registered with Hydra's ConfigStore.

Each YAML file under ``conf/<group>/`` starts from one of these schemas
(``defaults: [/schema/<group>@_here_: <name>]``), so a wrongly typed value (``algo.alpha=abc``) or a misspelt
key (``algo.alfa=0.1``) fails when the config is composed, naming the key. Unknown group options (``algo=foo``)
are rejected by Hydra itself with the list of valid options.
The comments documenting each key live beside the key in the YAML files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from hydra.core.config_store import ConfigStore


@dataclass
class TaxiEnvConfig:
    name: str = "taxi"
    kind: str = "taxi"
    rainy_probability: float = 1.0
    wall_penalty: float = -100.0
    time_limit: int = 200
    # Empty here on purpose: YAML dicts merge into defaults, so each env file must spell out its whole split.
    subrewards: Dict[str, Dict[str, float]] = field(default_factory=dict)


@dataclass
class SoftVIConfig:
    name: str = "soft_vi"
    alpha: float = 0.1
    gamma: float = 0.99
    iterations: int = 60
    subpolicy_tol: float = 1e-9
    max_iterations: int = 100_000


@dataclass
class TabularSoftQConfig:
    name: str = "tabular_soft_q"
    alpha: float = 0.1
    gamma: float = 0.99
    steps: int = 150_000
    subpolicy_steps: int = 300_000
    lr: float = 1.0
    lr_schedule: str = "visit"
    lr_power: float = 0.5
    lr_min: float = 0.0
    explore_temperature: Optional[float] = None
    eval_every: int = 1000


@dataclass
class ShapingConfig:
    modes: List[str] = field(default_factory=lambda: ["none"])
    subpolicies: Any = None  # tabular: one run folder; neural: a list of run folders
    zero_reward: Optional[str] = None
    where: str = "env"
    n_samples: int = 4
    prior_fade: Optional[List[int]] = None  # neural q_init: [start, end] frames over which the warm start fades out


@dataclass
class WandbConfig:
    project: Optional[str] = None  # None: offline run in <run>/wandb/ (blend_rl/logging.py)
    entity: Optional[str] = None
    group: Optional[str] = None
    name: Optional[str] = None
    tags: List[str] = field(default_factory=list)
    mode: Optional[str] = None  # online | offline | disabled; None: WANDB_MODE, else online iff project is set


@dataclass
class MlflowConfig:
    tracking_uri: Optional[str] = None  # None: the file store <run>/mlruns/
    experiment: str = "blend_rl"
    name: Optional[str] = None


@dataclass
class LoggerConfig:
    backends: List[str] = field(default_factory=lambda: ["tensorboard"])
    flush_secs: int = 10
    wandb: WandbConfig = field(default_factory=WandbConfig)
    mlflow: MlflowConfig = field(default_factory=MlflowConfig)


@dataclass
class Config:
    env: Any = None
    algo: Any = None
    shaping: ShapingConfig = field(default_factory=ShapingConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    experiment_name: str = "taxi_blend"
    seed: int = 0
    device: str = "cpu"
    threads: int = 1
    progress: bool = True


def register_configs() -> None:
    """Register every schema; called by the entry points before Hydra composes the config."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)
    # Schemas live in their own "schema/" groups so that Hydra's "Available options" lists show only real choices.
    cs.store(group="schema/env", name="taxi", node=TaxiEnvConfig)
    cs.store(group="schema/algo", name="soft_vi", node=SoftVIConfig)
    cs.store(group="schema/algo", name="tabular_soft_q", node=TabularSoftQConfig)
    cs.store(group="schema/shaping", name="shaping", node=ShapingConfig)
    cs.store(group="schema/logger", name="logger", node=LoggerConfig)
    # Imported here, not at the top: both extend the root schema registered above (drum last: it extends the
    # neural one).
    from blend_rl.drum.config import register_drum_configs
    from blend_rl.neural.config import register_neural_configs

    register_neural_configs(cs)  # neural groups (collector, checkpoint) and top-level keys (resume)
    register_drum_configs(cs)  # drum groups, the top-level `score` key, and evaluate.py's schema
