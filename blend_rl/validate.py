"""Every check of a composed config that needs no work: ranges, unknown keys, devices, input files.

One home for them, called twice:

* by ``train.py`` before Hydra creates the run folder: :class:`blend_rl.callbacks.ValidateCallback` is registered
  in ``conf/config.yaml``
  (``hydra.callbacks``) and Hydra 1.3 calls ``on_run_start`` / ``on_multirun_start`` before ``run_job`` makes the
  output directory (``hydra/_internal/hydra.py``: ``Hydra.run`` calls ``callbacks.on_run_start`` and only then
  ``run_job``, whose first step is the ``mkdir``). A refused config prints one line ``error: ...`` and exits 2,
  with nothing written;
* by :func:`blend_rl.run.run` at its top, for in-process callers (tests, benchmarks, notebooks): the same checks
  raise :class:`~blend_rl.errors.BlendError`.

Range rules are per schema (the dataclass of a config node, :func:`omegaconf.OmegaConf.get_type`, and its bases):
see :data:`RULES`. A message names the key, the value and the fix, e.g.
``algo.gamma=1.5 is outside (0, 1): set a discount such as algo.gamma=0.99``.

This module imports nothing heavy (no torch unless ``device`` names an accelerator), so a refused config answers
at once.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from blend_rl.config_values import raw as _raw
from blend_rl.config_values import show as _show
from blend_rl.errors import BlendError
from blend_rl.paths import REPO, resolve_path  # noqa: F401  (REPO: kept importable here)
from blend_rl.subpolicy_checks import NEURAL_RUNNERS, TABULAR_RUNNERS, check_subpolicies, check_subpolicy_counts

__all__ = ["RULES", "Range", "check_keys", "schema_label", "validate_config"]

#: Runner names of ``runner`` (blend_rl.run dispatches on them) and what kind of run each is: TABULAR_RUNNERS and
#: NEURAL_RUNNERS live in blend_rl.subpolicy_checks (imported above).
DEVICES = "cpu, cuda, cuda:N or auto"  # what blend_rl.device.resolve_device accepts


@dataclass(frozen=True)
class Range:
    """``low <(=) value <(=) high`` (a bound of None: unbounded); ``optional``: null is allowed too.

    ``what`` completes the fix "set <what> such as <key>=<example>"; ``example`` defaults to the schema's default.
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    what: str = "a value"
    optional: bool = False
    example: Any = None

    def holds(self, v: float) -> bool:
        if self.low is not None and (v <= self.low if self.low_open else v < self.low):
            return False
        return not (self.high is not None and (v >= self.high if self.high_open else v > self.high))

    def describe(self) -> str:
        if self.low is not None and self.high is not None:
            return (
                f"is outside {'(' if self.low_open else '['}{_num(self.low)}, {_num(self.high)}"
                f"{')' if self.high_open else ']'}"
            )
        if self.low is not None:
            return f"must be {'>' if self.low_open else '>='} {_num(self.low)}"
        return f"must be {'<' if self.high_open else '<='} {_num(self.high)}"


def positive(what: str, **kw) -> Range:
    return Range(0, low_open=True, what=what, **kw)


def at_least(low: float, what: str, **kw) -> Range:
    return Range(low, what=what, **kw)


def unit(what: str, **kw) -> Range:
    return Range(0, 1, what=what, **kw)


_TEMPERATURE = positive("a positive entropy temperature")
_DISCOUNT = Range(0, 1, low_open=True, high_open=True, what="a discount")
_OFF_POLICY = {
    "alpha": _TEMPERATURE,
    "gamma": _DISCOUNT,
    "frames": positive("a positive budget of env frames"),
    "subpolicy_frames": positive(
        "a positive budget of env frames per sub-policy (or null: algo.frames)", optional=True, example=10000
    ),
    "init_random_frames": at_least(0, "a number of uniformly random first frames"),
    "batch_size": positive("a positive number of transitions per update"),
    "buffer_size": positive("a positive replay capacity"),
    "utd_ratio": at_least(0, "an update-to-data ratio"),
    "tau": Range(0, 1, low_open=True, what="a Polyak rate"),
    "eval_every": positive("a positive evaluation interval in frames"),
    "eval_episodes": positive("a positive number of evaluation episodes"),
    "log_every": positive("a positive logging interval in frames"),
    "grad_clip": positive("a positive gradient-norm bound (or null: no clipping)", optional=True, example=10.0),
    "demo_limit": at_least(0, "a number of demonstrations (or null: all)", optional=True, example=10),
    "demo_ratio": unit("a share of every batch"),
    "pretrain_updates": at_least(0, "a number of pre-training updates"),
    "pretrain_log_every": positive("a positive logging interval in updates"),
    "bc_weight": at_least(0, "a behaviour-cloning weight"),
}
_TAXI = {
    "rainy_probability": unit("a probability that a move goes where it was meant"),
    "time_limit": positive("a positive episode step limit"),
}
#: Schema class name -> {key: Range}. A node's rules are those of its schema and of the schema's bases.
RULES: dict[str, dict[str, Range]] = {
    "Config": {"seed": at_least(0, "a seed"), "threads": at_least(1, "a number of torch threads")},
    "TaxiEnvConfig": _TAXI,
    "TaxiOneHotEnvConfig": _TAXI,
    "GymEnvConfig": {
        "time_limit": positive("a positive episode step limit (or null: the env's own)", optional=True, example=1000)
    },
    "SoftVIConfig": {
        "alpha": _TEMPERATURE,
        "gamma": _DISCOUNT,
        "iterations": positive("a positive number of value-iteration sweeps"),
        "subpolicy_tol": positive("a positive convergence tolerance"),
        "max_iterations": positive("a positive sweep limit"),
    },
    "TabularSoftQConfig": {
        "alpha": _TEMPERATURE,
        "gamma": _DISCOUNT,
        "steps": positive("a positive budget of env steps per learner"),
        "subpolicy_steps": positive("a positive budget of env steps per sub-policy"),
        "lr": positive("a positive learning rate"),
        "lr_power": at_least(0, "a decay power"),
        "lr_min": at_least(0, "a learning-rate floor"),
        "explore_temperature": positive(
            "a positive Boltzmann temperature (or null: alpha)", optional=True, example=0.1
        ),
        "eval_every": positive("a positive evaluation interval in env steps"),
    },
    "OffPolicyConfig": _OFF_POLICY,
    "SACConfig": {
        "actor_lr": positive("a positive learning rate"),
        "critic_lr": positive("a positive learning rate"),
        "alpha_lr": positive("a positive learning rate"),
        "min_alpha": positive("a positive temperature floor (or null: none)", optional=True, example=1e-3),
        "num_qvalue_nets": at_least(1, "a number of Q-nets"),
    },
    "SoftQConfig": {
        "lr": positive("a positive learning rate"),
        "explore_temperature": positive(
            "a positive Boltzmann temperature (or null: alpha)", optional=True, example=0.1
        ),
    },
    "CollectorConfig": {
        "num_workers": at_least(1, "a number of env workers"),
        "frames_per_batch": at_least(1, "a number of frames per batch"),
    },
    "CheckpointConfig": {
        "every": at_least(0, "a checkpoint interval in frames (0: only at the end)"),
        "pretrain_every": at_least(0, "a checkpoint interval in pre-training updates"),
        "keep": at_least(1, "a number of checkpoints kept"),
    },
    "ShapingConfig": {
        "n_samples": at_least(1, "a number of action samples"),
        "gpi_frames": at_least(1, "a number of frames for the gpi critics"),
        "gpi_steps": at_least(1, "a number of critic updates"),
        "gpi_batch_size": at_least(1, "a batch size"),
        "gpi_lr": positive("a positive learning rate"),
        "gpi_tau": Range(0, 1, low_open=True, what="a target-network Polyak rate"),
    },
    "LoggerConfig": {"flush_secs": positive("a positive flush interval in seconds")},
    "DrumEnvConfig": {
        "dof": at_least(1, "a number of arm joints"),
        "control_hz": positive("a positive control rate in Hz"),
        "max_delta": positive("a positive largest target change per step [rad]"),
        "count_in_s": at_least(0, "a count-in in seconds"),
        "tail_s": at_least(0, "a tail in seconds"),
        "min_gap_s": at_least(0, "a minimum onset gap in seconds"),
        "refractory_s": at_least(0, "a refractory time in seconds"),
        "hit_tolerance_s": positive("a positive hit tolerance in seconds"),
        "hit_sigma_s": positive("a positive timing width in seconds"),
        "velocity_sigma": positive(
            "a positive velocity width (or null: velocity ignored)", optional=True, example=30.0
        ),
        "init_noise": at_least(0, "a start-posture noise"),
        "random_duration_s": positive("a positive score length in seconds"),
        "random_off_grid_prob": unit("a probability"),
        "random_sustain_prob": unit("a probability"),
        "n_upcoming": at_least(1, "a number of upcoming notes observed"),
        "horizon_s": positive("a positive look-ahead in seconds"),
        "render_width": at_least(1, "a width in pixels"),
        "render_height": at_least(1, "a height in pixels"),
        "eval_video_s": at_least(0, "a video length in seconds (0: none)"),
        "eval_window_s": positive("a positive onset matching window in seconds"),
    },
    "EvaluateConfig": {
        "seed": at_least(0, "a seed"),
        "threads": at_least(1, "a number of torch threads"),
        "video_fps": positive("a positive frame rate"),
        "audio_rate": positive("a positive sample rate in Hz"),
    },
}


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


def _schema(node: Any) -> type | None:
    """The dataclass schema of a config node, or None (a plain dict, a list, a value)."""
    if not isinstance(node, DictConfig):
        return None
    try:
        t = OmegaConf.get_type(node)
    except Exception:  # noqa: BLE001 - an interpolation that does not resolve: no schema to check against
        return None
    return t if isinstance(t, type) and dataclasses.is_dataclass(t) else None


def _rules(schema: type) -> dict[str, Range]:
    out: dict[str, Range] = {}
    for cls in reversed(schema.__mro__):
        out.update(RULES.get(cls.__name__, {}))
    return out


def _default(schema: type, key: str) -> Any:
    for f in dataclasses.fields(schema):
        if f.name == key:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
                return f.default_factory()  # type: ignore[misc]
    return None


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# ------------------------------------------------------------------------------------------------------ keys


def run_kind(cfg: Any) -> str:
    """``tabular``, ``neural`` or ``drum``: which family of schemas a composed run config belongs to."""
    name = str(cfg.get("runner", "")) if isinstance(cfg, DictConfig) else ""
    env = cfg.get("env") if isinstance(cfg, DictConfig) else None
    kind = str(env.get("kind", "")) if isinstance(env, DictConfig) else ""
    if name == "drum_trajopt" or kind == "drumkit":
        return "drum"
    return "tabular" if name in TABULAR_RUNNERS else "neural"


#: The root schema each kind of run is built from (the registered root extends Config by the neural keys
#: collector / checkpoint / resume and the drum key score; a run of one kind is told about its own).
_ROOTS = {
    "tabular": ("Config", "blend_rl/config.py"),
    "neural": ("NeuralRootConfig", "blend_rl/neural/config.py"),
    "drum": ("DrumRootConfig", "blend_rl/drum/config.py"),
}


def root_keys(kind: str, schema: type) -> list[str]:
    """The top-level keys a run of ``kind`` uses (all of ``schema``'s for drum runs)."""
    from blend_rl.config import Config

    keys = [f.name for f in dataclasses.fields(schema)]
    if kind == "tabular":
        return [k for k in keys if k in Config.__dataclass_fields__]
    if kind == "neural":
        return [k for k in keys if k != "score"]
    return keys


def schema_label(schema: type, path: str, kind: str | None) -> tuple[str, list[str]]:
    """``(label, keys)``: how a message names the schema of the node at ``path`` and the keys to offer."""
    keys = [f.name for f in dataclasses.fields(schema)]
    if (
        path == ""
        and kind is not None
        and schema.__name__ in ("Config", "NeuralRootConfig", "DrumRootConfig", "RootConfig")
    ):
        name, where = _ROOTS[kind]
        return f"the top-level schema of a {kind} run ({name}, {where})", root_keys(kind, schema)
    where = schema.__module__.replace(".", "/") + ".py"
    for name, module in _ROOTS.values():
        if schema.__name__ == name:
            where = module  # the roots made by make_dataclass live in module "types"
    return f"the {path or 'top-level'} schema {schema.__name__} ({where})", keys


def unknown_key_message(path: str, key: str, schema: type, kind: str | None, value: Any = None) -> str:
    full = f"{path}.{key}" if path else key
    label, keys = schema_label(schema, path, kind)
    close = difflib.get_close_matches(key, keys, n=1, cutoff=0.6)
    hint = f"did you mean {path + '.' if path else ''}{close[0]}? " if close else ""
    shown = "" if value is None else f"={_show(value)}"
    prog = "evaluate.py" if kind == "evaluate" else "train.py"
    return (
        f"{full}{shown} is not a key of {label}: {hint}its keys are {', '.join(keys)} "
        f"(`python {prog} --help` documents each)"
    )


def check_keys(cfg: Any, kind: str | None = None, path: str = "") -> None:
    """Refuse keys that a node's schema lacks: ``+foo=1`` and ``+algo.alfa=0.5`` are added by Hydra with the
    struct flag off, so composition accepts them; here they fail like any misspelt key."""
    schema = _schema(cfg)
    if schema is None:
        return
    if kind is None and path == "":
        kind = run_kind(cfg)
    fields = {f.name: f for f in dataclasses.fields(schema)}
    for key in cfg.keys():
        key = str(key)
        if path == "" and key == "hydra":
            continue
        if key not in fields:
            raise BlendError(unknown_key_message(path, key, schema, kind, _raw(cfg, key)))
        child = _raw(cfg, key)
        if isinstance(child, DictConfig):
            check_keys(child, kind, f"{path}.{key}" if path else key)


# ---------------------------------------------------------------------------------------------------- ranges


def _walk_floats(node: Any, path: str, schema: type | None = None, rel: tuple = ()) -> Iterable[tuple]:
    """``(path, value, schema, keys below the schema)`` for every float under ``node``."""
    if isinstance(node, DictConfig):
        own = _schema(node)
        if own is not None:
            schema, rel = own, ()
        for k in node.keys():
            if path == "" and k == "hydra":
                continue
            yield from _walk_floats(_raw(node, k), f"{path}.{k}" if path else str(k), schema, rel + (str(k),))
    elif isinstance(node, ListConfig):
        for i in range(len(node)):
            try:
                item = node[i]
            except Exception:  # noqa: BLE001
                continue
            yield from _walk_floats(item, f"{path}[{i}]", schema, rel + (i,))
    elif isinstance(node, float):
        yield path, node, schema, rel


def _nested_default(schema: type | None, rel: tuple) -> Any:
    if schema is None or not rel:
        return None
    value = _default(schema, str(rel[0]))
    for k in rel[1:]:
        if isinstance(value, dict) and k in value:
            value = value[k]
        elif isinstance(value, (list, tuple)) and isinstance(k, int) and k < len(value):
            value = value[k]
        else:
            return None
    return value


def check_finite(cfg: Any) -> None:
    """Every float anywhere in the config (weights, penalties, rates, temperatures) is finite."""
    for path, v, schema, rel in _walk_floats(cfg, ""):
        if not math.isfinite(v):
            d = _nested_default(schema, rel)
            example = (
                f", e.g. {path}={_show(d)} (the default)"
                if _is_number(d) and math.isfinite(d)
                else " (its comment: `python train.py --help`)"
            )
            raise BlendError(f"{path}={v} is not a finite number: give it a finite value{example}")


def check_ranges(node: Any, path: str = "") -> None:
    """Apply :data:`RULES` to ``node`` and everything under it."""
    schema = _schema(node)
    if schema is not None:
        for key, rule in _rules(schema).items():
            if key not in node:
                continue
            v = _raw(node, key)
            full = f"{path}.{key}" if path else key
            if v is None and rule.optional:
                continue
            if not _is_number(v):
                if v is None:
                    raise BlendError(f"{full}=null: set {rule.what} such as {full}={_example(schema, key, rule)}")
                continue  # a type Hydra already checked (or an interpolation): nothing to range-check
            if not math.isfinite(float(v)):
                raise BlendError(
                    f"{full}={v} is not a finite number: set {rule.what} such as {full}={_example(schema, key, rule)}"
                )
            if not rule.holds(float(v)):
                raise BlendError(
                    f"{full}={v} {rule.describe()}: set {rule.what} such as {full}={_example(schema, key, rule)}"
                )
    if isinstance(node, DictConfig):
        for key in node.keys():
            if path == "" and key == "hydra":
                continue
            child = _raw(node, key)
            if isinstance(child, DictConfig):
                check_ranges(child, f"{path}.{key}" if path else str(key))


def _example(schema: type, key: str, rule: Range) -> str:
    if rule.example is not None:
        return _show(rule.example)
    d = _default(schema, key)
    if _is_number(d) and rule.holds(float(d)):
        return _show(d)
    low = rule.low if rule.low is not None else 0
    return _show(low + 1 if rule.low_open else low)


# ------------------------------------------------------------------------------------------ cross-key checks


def check_device(device: Any, key: str = "device") -> None:
    """``cpu``, ``auto``, ``cuda`` or ``cuda:N`` (:func:`blend_rl.device.resolve_device` resolves it at the start
    of the run), and the GPU must be there (torch is imported only to ask about one)."""
    d = str(device)
    if d in ("cpu", "auto"):
        return
    if d == "cuda" or (d.startswith("cuda:") and d[5:].isdigit()):
        build = _torch_cuda_build()
        if build is None:
            raise BlendError(
                f"{key}={d}: CUDA is not available here (this torch is a CPU-only build): set {key}=cpu "
                f"(or {key}=auto: CUDA where there is one)"
            )
        import torch

        if not torch.cuda.is_available():
            raise BlendError(
                f"{key}={d}: CUDA is not available here (torch {torch.__version__}, "
                f"{'CPU-only build' if torch.version.cuda is None else 'no GPU visible'}): "
                f"set {key}=cpu (or {key}=auto: CUDA where there is one)"
            )
        n = torch.cuda.device_count()
        if d.startswith("cuda:") and int(d[5:]) >= n:
            raise BlendError(f"{key}={d}: this machine has {n} CUDA device(s) (cuda:0..cuda:{n - 1}): set {key}=cuda:0")
        return
    raise BlendError(f"{key}={d} is not a device: choose {DEVICES} (e.g. {key}=cuda for a GPU)")


def _torch_cuda_build() -> str | None:
    """The CUDA version torch was built for (None: a CPU-only build), read from ``torch/version.py`` without
    importing torch (2-4 s); "unknown" when the file cannot be read (then torch itself is asked)."""
    import importlib.util
    import re

    try:
        spec = importlib.util.find_spec("torch")
        text = (Path(spec.origin).parent / "version.py").read_text() if spec and spec.origin else ""
    except (ImportError, OSError, ValueError):
        return "unknown"
    m = re.search(r"^cuda\s*(?::[^=]*)?=\s*(.+)$", text, re.M)
    if not m:
        return "unknown"
    value = m.group(1).strip().strip("'\"")
    return None if value == "None" else value


def check_budget(cfg: Any) -> None:
    """Neural runs: a budget that allows no update (every frame uniformly random, no pre-training) is refused."""
    algo = cfg.get("algo")
    if not isinstance(algo, DictConfig) or "init_random_frames" not in algo or "frames" not in algo:
        return
    frames, random_frames = _raw(algo, "frames"), _raw(algo, "init_random_frames")
    pretrain = _raw(algo, "pretrain_updates") or 0
    if not (_is_number(frames) and _is_number(random_frames) and _is_number(pretrain)):
        return
    if frames <= random_frames and pretrain <= 0:
        raise BlendError(
            f"algo.frames={frames} <= algo.init_random_frames={random_frames}: every frame of the run "
            f"would be a uniformly random action and no update would train the policy; raise algo.frames "
            f"above {random_frames} or lower algo.init_random_frames (e.g. "
            f"algo.init_random_frames={min(int(random_frames), max(0, int(frames) // 10))})"
        )


def is_torch_file(path: Path) -> bool:
    """Whether ``path`` is a ``torch.save`` archive (a zip holding ``<name>/data.pkl``); no torch needed."""
    try:
        if not zipfile.is_zipfile(path):
            return False
        with zipfile.ZipFile(path) as z:
            return any(n.endswith("data.pkl") for n in z.namelist())
    except (OSError, zipfile.BadZipFile):
        return False


def check_skills(cfg: Any) -> None:
    """Drum runs: ``env.skills`` (stroke ProMPs) must name a readable ``torch.save`` file."""
    env = cfg.get("env")
    if not isinstance(env, DictConfig) or str(env.get("kind", "")) != "drumkit":
        return
    skills = _raw(env, "skills")
    if skills is None or not isinstance(skills, str):
        return
    from blend_rl.drum.config import SKILLS_HINT

    path = resolve_path(skills)
    if not path.is_file():
        raise BlendError(
            f"env.skills={skills}: stroke skills file {path} does not exist; make it with "
            f"`{SKILLS_HINT}` (or set env.skills=data/drum/skills.pt, the shipped one)"
        )
    if not is_torch_file(path):
        raise BlendError(
            f"env.skills={skills}: {path} is not a torch file (torch.save archive) of stroke skills; "
            f"remake it with `{SKILLS_HINT}` (or set env.skills=data/drum/skills.pt, the shipped one)"
        )


def validate_config(cfg: Any) -> None:
    """Every check of a composed run config that needs no work; raises :class:`BlendError` naming key, value, fix.

    Accepts the config with or without its ``hydra`` node (a callback sees it, :func:`blend_rl.run.run` not).
    """
    if not isinstance(cfg, DictConfig):
        return
    check_keys(cfg)
    check_ranges(cfg)
    check_finite(cfg)
    if "device" in cfg:
        check_device(_raw(cfg, "device"))
    check_subpolicies(cfg)
    check_subpolicy_counts(cfg)
    if str(cfg.get("runner")) in NEURAL_RUNNERS:
        check_budget(cfg)
    check_skills(cfg)


def validate_evaluate_config(cfg: Any) -> None:
    """``evaluate.py``'s own keys: unknown keys (``+foo=1``) and ranges (evaluate's branch logic checks the rest)."""
    if not isinstance(cfg, DictConfig):
        return
    check_keys(cfg, kind="evaluate")
    check_ranges(cfg)
