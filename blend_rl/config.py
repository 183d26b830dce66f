"""Structured config schemas, registered with Hydra's ConfigStore.

Each YAML file under ``conf/<group>/`` starts from one of these schemas
(``defaults: [/schema/<group>@_here_: <name>]``), so a wrongly typed value (``algo.alpha=abc``) or a misspelt
key (``algo.alfa=0.1``) fails when the config is composed, naming the key. Unknown group options (``algo=foo``)
are rejected by Hydra itself with the list of valid options.
The comments documenting each key live beside the key in the YAML files.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore


@dataclass
class TaxiEnvConfig:
    name: str = "taxi"
    kind: str = "taxi"
    rainy_probability: float = 1.0
    wall_penalty: float = -100.0
    time_limit: int = 200
    # Empty here on purpose: YAML dicts merge into defaults, so each env file must spell out its whole split.
    subrewards: dict[str, dict[str, float]] = field(default_factory=dict)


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
    explore_temperature: float | None = None
    eval_every: int = 1000
    subpolicy_start: str = "env"  # env | uniform: where sub-policy training episodes start


@dataclass
class ShapingConfig:
    modes: list[str] = field(default_factory=lambda: ["none"])
    subpolicies: Any = None  # tabular: one run folder; neural: a list of run folders
    zero_reward: str | None = None
    where: str = "env"
    n_samples: int = 4
    prior_fade: list[int] | None = None  # neural q_init: [start, end] frames over which the warm start fades out
    entropy_correction: bool = False  # q_init / q_sum: sum_i Q_i - (n - 1) Q_0
    weights: list[float] | None = None  # value / value_corrected: Phi = sum_i beta_i V_i (null: all 1)
    scale_fade: list[float] | None = None  # value / value_corrected: [start, end] over which Phi fades to 0
    # neural gpi: successor critics per sub-policy and sub-reward (blend_rl/neural/gpi.py)
    gpi_frames: int = 2000  # task-env frames collected by the sub-policies (the mode's cost)
    gpi_steps: int = 2000  # Adam updates of each sub-policy's critics
    gpi_batch_size: int = 256
    gpi_hidden: list[int] = field(default_factory=lambda: [64, 64])
    gpi_lr: float = 1.0e-3
    gpi_tau: float = 0.01  # target-network Polyak rate


@dataclass
class WandbConfig:
    project: str | None = None  # None: offline run in <run>/wandb/ (blend_rl/logging.py)
    entity: str | None = None
    group: str | None = None
    name: str | None = None
    tags: list[str] = field(default_factory=list)
    mode: str | None = None  # online | offline | disabled; None: WANDB_MODE, else online iff project is set


@dataclass
class MlflowConfig:
    tracking_uri: str | None = None  # None: the file store <run>/mlruns/
    experiment: str = "blend_rl"
    name: str | None = None


@dataclass
class LoggerConfig:
    backends: list[str] = field(default_factory=lambda: ["tensorboard"])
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
    overwrite: bool = False  # a fresh run into a folder holding a run moves that run aside (blend_rl.run_folder)


_RESOLVER = re.compile(r"\$\{\s*[\w.\-]+\s*:")  # ${name:...}: a resolver call (oc.env, now, any custom one)


def _as_data(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _as_data(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_as_data(v) for v in value]
    if isinstance(value, str) and _RESOLVER.search(value):
        return value.replace("${", "\\${")  # OmegaConf's escape: the text stays as written
    return value


def load_saved_config(path: str | Path):
    """A run's saved ``config.yaml`` (or ``overrides.yaml``) as data: a ``DictConfig`` / ``ListConfig``.

    Resolver interpolations in the file (``${oc.env:HOME}``, ``${now:...}``, any registered resolver) are not
    evaluated, ever: they read back as the literal text. Plain references to keys of the same file (``${algo.frames}``)
    still resolve, since they only repeat the file's own values. Read values as usual (attribute access,
    ``OmegaConf.to_container(cfg, resolve=True)``); ``resolve=False`` shows OmegaConf's escape ``\\${``. Every
    loader of a saved config (evaluate, resume, report, shaping) goes through here. Raises what
    :func:`omegaconf.OmegaConf.load` raises (OSError, yaml errors).
    """
    from omegaconf import OmegaConf

    loaded = OmegaConf.load(Path(path))
    return OmegaConf.create(_as_data(OmegaConf.to_container(loaded, resolve=False)))


def register_base_configs(cs: ConfigStore) -> None:
    """Register the generic schemas (the root ``base_config`` and the tabular groups) in ``cs``.

    The entry points call :func:`blend_rl.schema.register_configs`, which adds the neural and drum schemas after
    these (they extend the root registered here); this module imports nothing of theirs.
    """
    cs.store(name="base_config", node=Config)
    # Schemas live in their own "schema/" groups so that Hydra's "Available options" lists show only real choices.
    cs.store(group="schema/env", name="taxi", node=TaxiEnvConfig)
    cs.store(group="schema/algo", name="soft_vi", node=SoftVIConfig)
    cs.store(group="schema/algo", name="tabular_soft_q", node=TabularSoftQConfig)
    cs.store(group="schema/shaping", name="shaping", node=ShapingConfig)
    cs.store(group="schema/logger", name="logger", node=LoggerConfig)
