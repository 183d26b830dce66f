"""Structured config schemas, registered with Hydra's ConfigStore.

Each YAML file under ``conf/<group>/`` starts from one of these schemas
(``defaults: [/schema/<group>@_here_: <name>]``), so a wrongly typed value (``algo.alpha=abc``) or a misspelt
key (``algo.alfa=0.1``) fails when the config is composed, naming the key. Unknown group options (``algo=foo``)
are rejected by Hydra itself with the list of valid options.
Each key's default and its comment live here, once (the ``#:`` lines above the field, or the comment at its end:
:func:`schema_comments`); a YAML option file sets only what that option changes, with its own comment why
(``tests/test_config_defaults.py`` holds the files to it).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import io
import re
import sys
import tokenize
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING


@dataclass
class TaxiEnvConfig:
    #: label of this env in metrics.json and reports
    name: str = "taxi"
    #: which env builder to use (only taxi for the tabular experiments)
    kind: str = "taxi"
    #: probability a move goes as intended; < 1 turns on Taxi-v4 is_rainy (lateral slips)
    rainy_probability: float = 1.0
    #: reward added when a move leaves the taxi where it was (wall or grid edge)
    wall_penalty: float = -100.0
    #: episode step limit: truncation, bootstrapped by learners, not a terminal state
    time_limit: int = 200
    # Empty here on purpose: YAML dicts merge into defaults, so each env file must spell out its whole split.
    #: sub-reward name -> {reward term: weight}; the groups must sum to the full reward
    subrewards: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass
class SoftVIConfig:
    #: algorithm label in metrics.json
    name: str = "soft_vi"
    #: entropy temperature: V = alpha * logsumexp(Q / alpha)
    alpha: float = 0.1
    #: discount factor (also used in the potential difference gamma*Phi(s') - Phi(s))
    gamma: float = 0.99
    #: soft Bellman backups for each composite learner (x-axis of its learning curve)
    iterations: int = 60
    #: sub-policies are iterated to convergence: stop when max |Q_k+1 - Q_k| < tol
    subpolicy_tol: float = 1e-9
    #: safety cap on sub-policy iterations (error if not converged by then)
    max_iterations: int = 100_000


@dataclass
class TabularSoftQConfig:
    #: algorithm label in metrics.json
    name: str = "tabular_soft_q"
    #: entropy temperature of the soft Bellman target alpha * logsumexp(Q / alpha)
    alpha: float = 0.1
    #: discount factor (also used in the potential difference)
    gamma: float = 0.99
    #: env steps for each composite learner (x-axis of its learning curve)
    steps: int = 150_000
    #: env steps for each sub-policy (reported separately, never in the composite's count)
    subpolicy_steps: int = 300_000
    #: learning rate (initial rate for the linear and visit schedules)
    lr: float = 1.0
    #: constant | linear (to lr_min over `steps`) | visit (lr / n(s,a)^lr_power)
    lr_schedule: str = "visit"
    #: exponent of the visit-count schedule (0.5 was best for `none` of 0.5/0.7/1)
    lr_power: float = 0.5
    #: floor of the decaying schedules
    lr_min: float = 0.0
    #: Boltzmann temperature of the behaviour policy; null = alpha (MaxEnt-consistent)
    explore_temperature: float | None = None
    #: env steps between exact evaluations of the greedy policy (curve resolution)
    eval_every: int = 1000
    #: where sub-policy training episodes start: env (Taxi's own starts) or uniform (every non-terminal state equally
    #: likely: coverage); the composite always starts as the env does
    subpolicy_start: str = "env"


@dataclass
class ShapingConfig:
    """The composition modes and what they read: the base of every ``conf/shaping/<mode>.yaml``.

    A mode file starts from this schema (``defaults: [/schema/shaping@_here_: shaping, _self_]``) and sets only what
    differs: ``modes: [<mode>]`` and any key whose value that mode needs changed. A new mode's own keys go here, each
    with its default and its ``#:`` comment (``train.py --help`` shows it), and a tabular / neural run that does not
    read a key refuses it set (``validate.py``, ``experiments/taxi_blend.check_options``).
    """

    #: composition mode(s) to run, learned side by side with the same seed; registry: blend_rl/shaping/modes.py
    modes: list[str] = field(default_factory=lambda: ["none"])
    #: neural: the sub-policies' run folders, one per sub-reward in env.subrewards order, each a finished
    #: experiment=sac_gym run ([outputs/reach,outputs/push]); blend experiments train their own or take
    #: shaping.subpolicies_from
    subpolicies: Any = None
    #: reuse the sub-policies of another blend run (null = train them here): a taxi_blend run folder (its
    #: subpolicies.pt), a neural blend run or a stage-1 sweep folder (its subpolicies/<name>/ runs)
    subpolicies_from: Any = None
    #: neural value_corrected: run folder of a policy trained on the zero reward (same env)
    zero_reward: str | None = None
    #: neural: shape in the env (collector side) or on replay samples (replay)
    where: str = "env"
    #: neural SAC: action samples per state in V(s) = E[Q - alpha log pi] (16: +32 % time); gpi: candidate actions
    #: per sub-policy (plus its deterministic one) scored by max_i Q^{pi_i}_r, and next-state action samples in the
    #: critics' targets
    n_samples: int = 4
    #: neural q_init / gpi_init: [start, end] online frames; the warm start's weight is 1 up to start, falls linearly
    #: to 0 at end (then the learner's own critic alone); null = keep it throughout
    prior_fade: list[int] | None = None
    #: q_init / q_sum: prior sum_i Q_i - (n-1) Q_0 (each Q_i counts the entropy bonus; true = once); neural runs take
    #: Q_0 from shaping.zero_reward
    entropy_correction: bool = False
    #: value / value_corrected: one beta_i per sub-policy (env.subrewards order), Phi = sum_i beta_i V_i
    #: (value_corrected: - (sum_i beta_i - 1) V_0); null = all 1
    weights: list[float] | None = None
    #: value / value_corrected: [start, end] steps (soft VI: iterations, neural: online frames); Phi is scaled by 1 up
    #: to start, linearly to 0 at end (the learner ends on the unshaped task); null = never
    scale_fade: list[float] | None = None
    # gpi_*: neural GPI only (successor critics per sub-policy and sub-reward, blend_rl/neural/gpi.py); a tabular run
    # refuses them set away from these defaults
    #: neural gpi: task-env frames the sub-policies collect, in turn, for the critics (the mode's cost: metrics.json
    #: frames)
    gpi_frames: int = 2000
    #: neural gpi: Adam updates of each sub-policy's critics (soft policy evaluation)
    gpi_steps: int = 2000
    #: neural gpi: transitions per update
    gpi_batch_size: int = 256
    #: neural gpi: hidden widths of each critic (one MLP per sub-reward, one for the entropy term)
    gpi_hidden: list[int] = field(default_factory=lambda: [64, 64])
    #: neural gpi: Adam learning rate of the critics
    gpi_lr: float = 1.0e-3
    #: neural gpi: target-network Polyak rate: target <- (1 - tau) target + tau online
    gpi_tau: float = 0.01


@dataclass
class WandbConfig:
    #: W&B project; null = offline (nothing leaves the machine), set = online
    project: str | None = None
    #: W&B team or user (null = the logged-in user's default)
    entity: str | None = None
    #: W&B run group, e.g. one per sweep (null = none)
    group: str | None = None
    #: W&B run name (null = the run folder's name)
    name: str | None = None
    #: W&B run tags
    tags: list[str] = field(default_factory=list)
    #: online | offline | disabled; null = WANDB_MODE if set, else online iff project is set
    mode: str | None = None


@dataclass
class MlflowConfig:
    #: null = file store <run>/mlruns/; or sqlite:///mlflow.db, http://host:5000, ...
    tracking_uri: str | None = None
    #: MLflow experiment the run goes into (created when missing)
    experiment: str = "blend_rl"
    #: MLflow run name (null = the run folder's name)
    name: str | None = None


@dataclass
class LoggerConfig:
    #: scalar sinks: any of tensorboard (event files), csv (scalars.csv), wandb, mlflow
    backends: list[str] = field(default_factory=lambda: ["tensorboard"])
    #: seconds between TensorBoard flushes
    flush_secs: int = 10
    wandb: WandbConfig = field(default_factory=WandbConfig)
    mlflow: MlflowConfig = field(default_factory=MlflowConfig)


@dataclass
class Config:
    env: Any = None
    algo: Any = None
    shaping: ShapingConfig = field(default_factory=ShapingConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    #: which runner blend_rl.run dispatches to: taxi_blend | neural | neural_blend | drum_trajopt (each experiment file
    #: sets its own)
    runner: str = MISSING
    #: master seed: same seed + same config = identical curves
    seed: int = 0
    #: torch device of networks, losses, replay storage, sub-policies, shaping: auto (cuda when present, else cpu) | cpu
    #: | cuda | cuda:N; envs step on the CPU; tabular: numpy
    device: str = "cpu"
    #: torch intra-op threads; keep 1 in sweeps (OpenMP collapses when jobs share cores)
    threads: int = 1
    #: show a tqdm progress bar on stderr
    progress: bool = True
    #: a fresh run into a folder holding a run: true moves the old run to <folder>.old-<k>
    overwrite: bool = False


_RESOLVER = re.compile(r"\$\{\s*[\w.\-]+\s*:")  # ${name:...}: a resolver call (oc.env, now, any custom one)


def _as_data(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _as_data(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_as_data(v) for v in value]
    if isinstance(value, str) and _RESOLVER.search(value):
        return value.replace("${", "\\${")  # OmegaConf's escape: the text stays as written
    return value


#: Keys renamed since a run saved its config: old top-level key -> new one.
RENAMED_KEYS = {"experiment_name": "runner"}


def upgrade_saved_config(data: Any) -> Any:
    """A saved config (a mapping) or override list (``overrides.yaml``) in today's keys; anything else unchanged.

    ``experiment_name`` is now ``runner``; a run folder given as a string in ``shaping.subpolicies`` (the tabular
    ``subpolicies.pt`` folder, or another blend run whose sub-policies a blend run reused) is now
    ``shaping.subpolicies_from``, ``shaping.subpolicies`` keeping the list of sub-policy run folders only.
    """
    if isinstance(data, dict):
        out = {RENAMED_KEYS.get(k, k): v for k, v in data.items()}
        shaping = out.get("shaping")
        if isinstance(shaping, dict) and isinstance(shaping.get("subpolicies"), str):
            shaping = dict(shaping)
            shaping.setdefault("subpolicies_from", shaping["subpolicies"])
            shaping["subpolicies"] = None
            out["shaping"] = shaping
        return out
    if isinstance(data, list):
        return [_upgrade_override(o) if isinstance(o, str) else o for o in data]
    return data


def _upgrade_override(override: str) -> str:
    key, sep, value = override.partition("=")
    prefix = key[: len(key) - len(key.lstrip("+~"))]
    bare = key.lstrip("+~")
    if bare in RENAMED_KEYS:
        return f"{prefix}{RENAMED_KEYS[bare]}{sep}{value}"
    if bare == "shaping.subpolicies" and sep and value.strip() not in ("", "null") and not value.startswith("["):
        return f"{prefix}shaping.subpolicies_from{sep}{value}"
    return override


def load_saved_config(path: str | Path):
    """A run's saved ``config.yaml`` (or ``overrides.yaml``) as data: a ``DictConfig`` / ``ListConfig``.

    Resolver interpolations in the file (``${oc.env:HOME}``, ``${now:...}``, any registered resolver) are not
    evaluated, ever: they read back as the literal text. Plain references to keys of the same file (``${algo.frames}``)
    still resolve, since they only repeat the file's own values. Keys renamed since the run saved its config read
    back under today's names (:func:`upgrade_saved_config`: ``experiment_name`` is ``runner``). Read values as
    usual (attribute access, ``OmegaConf.to_container(cfg, resolve=True)``); ``resolve=False`` shows OmegaConf's
    escape ``\\${``. Every loader of a saved config (evaluate, resume, report, shaping) goes through here. Raises what
    :func:`omegaconf.OmegaConf.load` raises (OSError, yaml errors).
    """
    from omegaconf import OmegaConf

    loaded = OmegaConf.load(Path(path))
    return OmegaConf.create(_as_data(upgrade_saved_config(OmegaConf.to_container(loaded, resolve=False))))


# -------------------------------------------------------------------------------------------- key comments


@functools.cache
def _module_comments(path: str) -> tuple[dict[int, str], set[int], dict[str, list[ast.ClassDef]]]:
    """``({line: comment}, {comment-only lines}, {class name: [ClassDef, ...]})`` of one source file."""
    text = Path(path).read_text()
    comments: dict[int, str] = {}
    alone: set[int] = set()
    code_lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string
        elif tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT, tokenize.ENDMARKER):
            code_lines.update(range(tok.start[0], tok.end[0] + 1))
    alone = {line for line in comments if line not in code_lines}
    classes: dict[str, list[ast.ClassDef]] = {}
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ClassDef):
            classes.setdefault(node.name, []).append(node)
    return comments, alone, classes


def _own_comments(cls: type) -> dict[str, str]:
    module = sys.modules.get(cls.__module__)
    path = getattr(module, "__file__", None)
    if not path or not path.endswith(".py"):
        return {}  # a schema made by make_dataclass has no source to read
    comments, alone, classes = _module_comments(path)
    out: dict[str, str] = {}
    for node in classes.get(cls.__name__, []):
        for stmt in node.body:
            if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)):
                continue
            above, line = [], stmt.lineno - 1
            while line in alone and comments[line].startswith("#:"):
                above.insert(0, comments[line][2:].strip())
                line -= 1
            trailing = comments.get(stmt.end_lineno, "") if stmt.end_lineno not in alone else ""
            text = " ".join([*above, trailing.lstrip("#").strip()] if trailing else above).strip()
            if text:
                out[stmt.target.id] = text
    return out


def schema_comments(cls: type) -> dict[str, str]:
    """``{field: comment}`` of a schema dataclass and its bases, read from the source (the class's own first).

    A key's comment is the ``#:`` lines right above its field, or the ``# ...`` comment at the end of the field's
    line (both: joined). ``train.py --help`` shows them beside the keys a conf/ file leaves to the schema.
    """
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if dataclasses.is_dataclass(klass):
            out.update(_own_comments(klass))
    return out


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
