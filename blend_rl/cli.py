"""The command-line surface of ``train.py`` and ``evaluate.py``: ``--help``, and one line for every rejected override.

* :func:`entry_point` runs a ``@hydra.main`` function. ``--help`` / ``-h`` prints :func:`help_text`: the groups the
  entry point accepts (never the ``schema/*`` groups that only hold the typed schemas) and every key of the selected
  config with its comment from ``conf/`` (``python train.py experiment=drum_sac --help`` documents drum_sac's
  keys). A rejected override (a misspelt key, a wrong type, an unknown option, bad syntax) prints one line
  ``error: ...`` and exits 2, as a :class:`~blend_rl.errors.BlendError` from the run does.
* :func:`task` wraps the task function: a :class:`BlendError` becomes ``error: ...`` and exit 2.

Hydra prints composition errors itself, over several lines and with a hint (``+key=value``) that would append an
unknown key. To word them, :func:`entry_point` sets ``HYDRA_FULL_ERROR`` for the composition only (so Hydra raises
instead of printing) and :func:`task` takes it away again when the task starts (so a crash inside a run is shown
the way Hydra always shows it). A user who sets ``HYDRA_FULL_ERROR`` gets Hydra's own behaviour throughout.

Nothing here imports torch (or anything else heavy): ``--help`` and a refused override answer at once.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from blend_rl.errors import BlendError

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"
_OURS = "BLEND_RL_SET_HYDRA_FULL_ERROR"


def refuse(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def task(fn: Callable) -> Callable:
    """Decorate a Hydra task function: BlendError, and a full or read-only disk, -> one line and exit 2; Hydra
    reports other errors as usual."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if os.environ.pop(_OURS, None) is not None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        try:
            return fn(*args, **kwargs)
        except BlendError as exc:
            refuse(str(exc))
        except OSError as exc:  # one line naming the file; atomic writes left no half-written file
            from blend_rl.run_folder import disk_error_line

            line = disk_error_line(exc)
            if line is None:
                raise
            refuse(line)

    return wrapper


_HELD: list[int] | None = None  # while a hold is on (hold_ctrl_c): the Ctrl-Cs that came during it; else None


def hold_ctrl_c() -> None:
    """From here until :func:`release_ctrl_c`, a Ctrl-C (SIGINT) is only recorded.

    The entry points hold it over their start-up: torch's and MuJoCo's C++ modules abort the whole process
    (``terminate called after throwing ... KeyboardInterrupt``, exit -6) when a Ctrl-C lands while they load, and
    Hydra's composition is not written to be interrupted (one landed there once and came out as a misspelt-key
    error). A no-op outside the main thread (signal handlers can only be set there)."""
    import signal
    import threading

    global _HELD
    if threading.current_thread() is not threading.main_thread() or _HELD is not None:
        return
    held: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    _HELD = held


def release_ctrl_c() -> None:
    """End the hold of :func:`hold_ctrl_c` (Python's own Ctrl-C again); a Ctrl-C that came during it is raised here,
    as KeyboardInterrupt, at this safe point. A no-op when no hold is on."""
    import signal

    global _HELD
    if _HELD is None:
        return
    held, _HELD = _HELD, None
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if held:
        raise KeyboardInterrupt


def ctrl_c(message: str) -> None:
    """A Ctrl-C outside the training loop (which saves and exits 130 itself): ``message`` and exit 130, no traceback."""
    print(f"\nCtrl-C: stopped; {message}", file=sys.stderr)
    sys.exit(130)


def entry_point(
    main: Callable,
    *,
    config_name: str,
    prog: str,
    argv: list[str] | None = None,
    ctrl_c_message: str = "nothing was being trained",
) -> Any:
    """Run the ``@hydra.main`` function ``main`` for ``sys.argv``, answering ``--help`` and wording rejected input;
    a Ctrl-C that reaches here ends with ``ctrl_c_message`` and exit 130."""
    try:
        return _entry_point(main, config_name=config_name, prog=prog, argv=argv)
    except KeyboardInterrupt:
        from blend_rl.run_folder import discard_own_staging

        discard_own_staging()  # interrupted before the run settled Hydra's files: no empty staging folder stays
        ctrl_c(ctrl_c_message)


def _entry_point(main: Callable, *, config_name: str, prog: str, argv: list[str] | None) -> Any:
    from hydra._internal.utils import get_args_parser

    argv = sys.argv[1:] if argv is None else argv
    args = get_args_parser().parse_args(argv)
    name = args.config_name or config_name
    if args.help:
        try:
            text = help_text(name, list(args.overrides), prog=prog)
        except BlendError as exc:
            refuse(str(exc))
        except Exception as exc:  # noqa: BLE001 - a composition error: worded like any rejected override
            refuse(composition_message(exc, list(args.overrides), name))
        try:
            print(text)
            sys.stdout.flush()
        except BrokenPipeError:  # `--help | head`
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(0)
    own = "HYDRA_FULL_ERROR" not in os.environ
    if own:
        os.environ["HYDRA_FULL_ERROR"] = "1"
        os.environ[_OURS] = "1"
    try:
        return main()
    except Exception as exc:
        if own and is_composition_error(exc):
            refuse(composition_message(exc, list(args.overrides), name))
        raise
    finally:
        if os.environ.pop(_OURS, None) is not None:
            os.environ.pop("HYDRA_FULL_ERROR", None)


# -------------------------------------------------------------------------------------------- composition


def is_composition_error(exc: BaseException) -> bool:
    from hydra.errors import HydraException

    return isinstance(exc, HydraException)


def _override_value(overrides: list[str], full_key: str) -> str | None:
    for o in reversed(overrides):
        key, sep, value = o.lstrip("~+").partition("=")
        if sep and key == full_key:
            return value
    return None


def composition_message(exc: BaseException, overrides: list[str], config_name: str) -> str:
    """One line for a config that Hydra could not compose: the key, the value and the fix."""
    from hydra.errors import MissingConfigException, OverrideParseException
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

    from blend_rl.validate import schema_label, unknown_key_message

    cause = exc.__cause__
    text = str(exc)
    kind = "evaluate" if config_name == "evaluate" else kind_from_overrides(overrides, config_name)
    if isinstance(cause, (ConfigKeyError, ConfigAttributeError)) and getattr(cause, "full_key", None):
        full = str(cause.full_key)
        path, _, key = full.rpartition(".")
        schema = cause.object_type
        if isinstance(schema, type) and dataclasses.is_dataclass(schema):
            return unknown_key_message(path, key, schema, kind, _override_value(overrides, full))
        script = "evaluate.py" if config_name == "evaluate" else "train.py"
        return f"{full} is not a key here: check its spelling against `python {script} --help`"
    if isinstance(cause, ValidationError) and getattr(cause, "full_key", None):
        full = str(cause.full_key)
        path, _, key = full.rpartition(".")
        schema = cause.object_type
        value = _override_value(overrides, full)
        why = str(cause.msg).splitlines()[0].rstrip(".")
        fix = "give a value of the key's type"
        if isinstance(schema, type) and dataclasses.is_dataclass(schema) and key in schema.__dataclass_fields__:
            f = schema.__dataclass_fields__[key]
            label, _ = schema_label(schema, path, kind)
            default = (
                f.default
                if f.default is not dataclasses.MISSING
                else (f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
            )  # type: ignore[misc]
            fix = f"give {_type_name(f.type)} (key of {label}), e.g. {full}={_yaml(default)}"
        shown = f"={value}" if value is not None else ""
        return f"{full}{shown}: {why}; {fix}"
    if isinstance(exc, MissingConfigException):
        m = re.search(r"Could not find '([^']+)'", text)
        missing = m.group(1) if m else text.splitlines()[0]
        group, _, option = missing.rpartition("/")
        options = group_options(group) if group else []
        if options:
            return (
                f"Could not find '{missing}': {group}={option} is not an option of group {group}; choose one of "
                f"{', '.join(options)} (conf/{group}/)"
            )
        return " ".join(line.strip() for line in text.splitlines()[:1])
    if isinstance(exc, OverrideParseException):
        return (
            f"cannot parse the override ({text.splitlines()[0]}); write key=value, e.g. algo.alpha=0.1 "
            "(quote lists and values with spaces: 'shaping.modes=[none,value]')"
        )
    first = [line.strip() for line in text.splitlines() if line.strip()]
    return " ".join(first[:3]) if first else type(exc).__name__


def _type_name(t: Any) -> str:
    s = t if isinstance(t, str) else getattr(t, "__name__", str(t))
    s = s.replace("typing.", "")
    names = {"int": "an integer", "float": "a number", "bool": "true or false", "str": "a string"}
    if s in names:
        return names[s]
    m = re.fullmatch(r"Optional\[(.*)\]", s)
    if m:
        return f"{_type_name(m.group(1))} or null"
    if s.startswith("List["):
        return "a list [a, b, ...]"
    if s.startswith("Dict["):
        return "a mapping {key: value, ...}"
    return f"a value of type {s}"


def _yaml(value: Any) -> str:
    from blend_rl.config_values import show as _show

    return _show(value)


def _read_yaml(path: Path) -> dict:
    import yaml

    try:
        return yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError):
        return {}


def _env_kind(option: str, depth: int = 0) -> Any:
    """``kind`` of the env option file ``option``: its own line, else what it starts from (the option it extends, or
    its schema's default: conf/ files leave the defaults to the schema)."""
    data = _read_yaml(CONF / "env" / f"{option}.yaml")
    if "kind" in data or depth > 8:
        return data.get("kind")
    for item in reversed(data.get("defaults", []) or []):  # the later entries override the earlier ones
        kind = None
        if isinstance(item, str) and item != "_self_":
            kind = _env_kind(item, depth + 1)
        elif isinstance(item, dict):
            for key, schema in item.items():
                if str(key).startswith("/schema/env"):
                    from hydra.core.config_store import ConfigStore

                    from blend_rl.schema import register_configs

                    register_configs()
                    try:
                        kind = ConfigStore.instance().load(f"schema/env/{schema}.yaml").node.get("kind")
                    except Exception:  # noqa: BLE001 - no such schema: the message says nothing of the kind
                        kind = None
        if kind is not None:
            return kind
    return None


def kind_from_overrides(overrides: list[str], config_name: str = "config") -> str:
    """``tabular`` / ``neural`` / ``drum`` for a command line whose config could not be composed (from the files)."""
    experiment = env = None
    for o in overrides:
        key, sep, value = o.lstrip("+").partition("=")
        if key == "experiment":
            experiment = value
        elif key == "env":
            env = value
        elif key == "runner":
            experiment = experiment or ""
    root = _read_yaml(CONF / f"{config_name}.yaml")
    for item in root.get("defaults", []) or []:
        if isinstance(item, dict) and "experiment" in item and experiment is None:
            experiment = item["experiment"]
    name, seen = None, set()
    while experiment and experiment not in seen:  # an experiment and the experiments it extends (drum_blend: drum_sac)
        seen.add(experiment)
        exp = _read_yaml(CONF / "experiment" / f"{experiment}.yaml")
        name = name or exp.get("runner")
        experiment = None
        for item in exp.get("defaults", []) or []:
            if isinstance(item, dict) and "override /env" in item and env is None:
                env = item["override /env"]
            elif isinstance(item, str) and item != "_self_" and not item.startswith("/"):
                experiment = experiment or item
    name = name or root.get("runner")
    kind = _env_kind(env) if env else None
    if name == "drum_trajopt" or kind == "drumkit":
        return "drum"
    return "tabular" if name == "taxi_blend" else "neural"


# ------------------------------------------------------------------------------------------------------ help


def group_options(group: str) -> list[str]:
    d = CONF / group
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def entry_groups(config_name: str) -> list[str]:
    """The config groups an entry point accepts: the folders under ``conf/`` (not hydra's, not ``schema/``).

    ``evaluate`` composes no group: it has none.
    """
    if config_name != "config":
        return []
    return sorted(
        p.name for p in CONF.iterdir() if p.is_dir() and p.name not in ("hydra", "schema") and any(p.glob("*.yaml"))
    )


_KEY = re.compile(r"^(\s*)(-\s+)?([A-Za-z_/@][\w/@ ]*?):(\s|$)(.*)$")


def _split_comment(rest: str) -> tuple[str, str]:
    """``value  # comment`` -> (value, comment), ignoring ``#`` inside quotes."""
    quote = None
    for i, ch in enumerate(rest):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or rest[i - 1] in " \t"):
            return rest[:i].strip(), rest[i + 1 :].strip()
    return rest.strip(), ""


def yaml_comments(path: Path, package: str) -> tuple[str, dict[str, str], dict[str, str]]:
    """``(description, {key path: comment}, {group: comment})`` of one conf file.

    ``package`` prefixes the file's keys (``env`` for ``conf/env/*.yaml``; ``# @package _global_`` resets it to
    the root). A comment line that follows a key's comment, indented, continues it. The group comments come from
    ``defaults:`` entries such as ``- env: taxi   # ...``.
    """
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return "", {}, {}
    description: list[str] = []
    comments: dict[str, str] = {}
    groups: dict[str, str] = {}
    stack: list[tuple[int, str]] = []
    last: str | None = None
    in_defaults = False
    seen_key = False
    for line in lines:
        stripped = line.strip()
        if not stripped:
            last = None
            continue
        if stripped.startswith("#"):
            text = stripped[1:].strip()
            if text.startswith("@package"):
                package = "" if "_global_" in text else text.split()[-1]
                continue
            if not seen_key:
                description.append(text)
            elif last is not None and line[0] in " \t":
                target = groups if last.startswith("group:") else comments
                k = last[6:] if last.startswith("group:") else last
                target[k] = (target.get(k, "") + " " + text).strip()
            else:
                last = None
            continue
        m = _KEY.match(line)
        if not m:
            last = None
            continue
        seen_key = True
        indent, dash, key, _, rest = len(m.group(1)), m.group(2), m.group(3).strip(), m.group(4), m.group(5)
        value, comment = _split_comment(rest)
        if indent == 0 and not dash:
            in_defaults = key == "defaults"
        if in_defaults:
            if dash:
                group = key.replace("override ", "").strip().lstrip("/")
                group = group.split("@")[0]
                if comment and not group.startswith("schema"):
                    groups[group] = comment
                last = f"group:{group}" if comment else None
            continue
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, key))
        full = ".".join([package] * bool(package) + [k for _, k in stack])
        if comment:
            comments[full] = comment
            last = full
        else:
            last = None
        # inline mappings ({a: 1, b: 2}) have no comments of their own; nothing more to record
    return " ".join(description), comments, groups


def _flat(node: Any, path: str = "") -> list[tuple[str, Any, bool]]:
    """``(path, value, is_mapping)`` for every node of a config, parents before children."""
    from omegaconf import DictConfig

    out = []
    if isinstance(node, DictConfig):
        for k in node.keys():
            if path == "" and k == "hydra":
                continue
            try:
                child = node[k]
            except Exception:  # noqa: BLE001 - an interpolation that resolves only in a run (${hydra:...})
                child = node._get_node(k)._value()
            p = f"{path}.{k}" if path else str(k)
            if isinstance(child, DictConfig) and len(child) > 0:
                out.append((p, None, True))
                out.extend(_flat(child, p))
            else:
                out.append((p, child, False))
    return out


def _schema_comments(cfg: Any, path: str = "") -> dict[str, str]:
    """``{key path: comment}`` from the schema dataclass of every node of ``cfg`` (config.schema_comments)."""
    from omegaconf import DictConfig, OmegaConf

    from blend_rl.config import schema_comments

    out: dict[str, str] = {}
    if not isinstance(cfg, DictConfig):
        return out
    cls = OmegaConf.get_type(cfg)
    if isinstance(cls, type) and dataclasses.is_dataclass(cls):
        out.update({f"{path}{k}": v for k, v in schema_comments(cls).items()})
    for key in cfg.keys():
        if path == "" and key == "hydra":
            continue
        child = cfg._get_node(key)
        if isinstance(child, DictConfig):
            out.update(_schema_comments(child, f"{path}{key}."))
    return out


def _description(group: str, choice: str | None) -> str:
    """The opening comment of the selected option file of ``group``."""
    return yaml_comments(CONF / group / f"{choice}.yaml", group)[0] if choice in group_options(group) else ""


def help_text(config_name: str, overrides: list[str], *, prog: str) -> str:
    """The ``--help`` page of ``prog`` for the config composed from ``overrides``."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from blend_rl.config_values import show as _show
    from blend_rl.schema import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name=config_name, overrides=overrides, return_hydra_config=True)
    choices = OmegaConf.to_container(cfg.hydra.runtime.choices, resolve=False) or {}
    description, root_comments, group_comments = yaml_comments(CONF / f"{config_name}.yaml", "")
    sources = [root_comments]
    for group in entry_groups(config_name):
        choice = choices.get(group)
        if choice:
            _, c, _ = yaml_comments(CONF / group / f"{choice}.yaml", group)
            sources.append(c)
    experiment = choices.get("experiment")
    exp_description = ""
    if experiment:
        exp_description, c, g = yaml_comments(CONF / "experiment" / f"{experiment}.yaml", "")
        sources.append(c)  # last: an experiment's comment says why it sets the value it sets
        group_comments = {**g, **group_comments}
    comments: dict[str, str] = {}
    for c in sources:
        comments.update(c)

    out = [f"{prog}: {description}" if description else prog, ""]
    if exp_description:
        out += [f"experiment={experiment}: {exp_description}", ""]
    groups = entry_groups(config_name)
    if groups:
        out.append("== Groups ==  (group=option; * = selected by this command line)")
        width = max(len(g) for g in groups)
        for g in groups:
            opts = ", ".join(("*" + o) if o == choices.get(g) else o for o in group_options(g))
            comment = group_comments.get(g) or (
                _description(g, choices[g]) if choices.get(g) else "not used by this experiment"
            )
            note = f"  # {comment}" if comment else ""
            out.append(f"  {g.ljust(width)}  {opts}{note}")
        out.append("")
    sel = " ".join(f"{g}={choices[g]}" for g in groups if choices.get(g))
    out.append(f"== Keys ==  (key=value; {sel or 'the defaults'}; comments from the config dataclasses and conf/)")
    # keys a selected option file leaves to its schema: the comment on the schema's field; for a schema without
    # field comments, the comment of the same key in another option of the group
    fallback: dict[str, str] = {}
    for group in (g for g in groups if g != "experiment"):
        for option in group_options(group):
            for k, v in yaml_comments(CONF / group / f"{option}.yaml", group)[1].items():
                fallback.setdefault(k, v)
    comments = {**fallback, **_schema_comments(cfg), **comments}
    rows = []
    flat = _flat(cfg)
    if config_name == "config":  # top-level keys of another kind of run (resume, score on a Taxi run) are left out
        from blend_rl.validate import _schema, root_keys, run_kind

        schema = _schema(cfg)
        if schema is not None:
            keep = set(root_keys(run_kind(cfg), schema))
            flat = [row for row in flat if row[0].split(".")[0] in keep]
    folded: list[str] = []  # mappings shown on one line (written inline in conf/: their keys have no comments)
    for path, value, mapping in flat:
        if any(path.startswith(f + ".") for f in folded):
            continue
        comment = comments.get(path, "")
        if mapping:
            inner = [p for p, _, _ in flat if p.startswith(path + ".")]
            if comment and not any(p in comments for p in inner):
                folded.append(path)
                value = OmegaConf.select(cfg, path)
            elif comment:
                rows.append((f"{path}:", comment))
                continue
            else:
                continue
        if value is None and not comment:
            continue  # a key of another kind of run (e.g. resume on a tabular one)
        shown = _show(value)
        if len(shown) > 36:
            shown = shown[:33] + "..."
        rows.append((f"{path}={shown}", comment))
    width = min(44, max((len(r[0]) for r in rows), default=0))
    for left, comment in rows:
        out.append(f"  {left.ljust(width)}  # {comment}" if comment else f"  {left}")
    if groups:
        out += ["", f"Another config's keys: python {prog} experiment=<name> --help (or any group=option)."]
    out += ["", f"Hydra's own flags (--multirun, --cfg job, hydra.run.dir=...): python {prog} --hydra-help"]
    return "\n".join(out)
