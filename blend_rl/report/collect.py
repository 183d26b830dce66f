"""Reading run folders: each folder below a root holding a ``metrics.json`` becomes one run record.

Also resolves the run folders a run's config names (sub-policies) and prints paths as the report shows them.
"""

from __future__ import annotations

import csv
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blend_rl.errors import BlendError
from blend_rl.report.modes import variant_label


@dataclass(eq=False)
class Run:
    """One run folder as the report reads it (:func:`collect_runs`); compared by identity."""

    run_dir: Path
    algo: str
    env: str
    seed: int
    x_unit: str  # "steps" (Taxi) or "frames" (neural runs)
    optimal_return: float | None  # None: unknown (neural runs)
    subreward: str | None  # a sub-policy trained on one sub-reward: a group of its own
    budget: int
    modes: dict  # metrics.json's per-mode entries, keyed by label (:func:`_labels`: ``q_init+ec``, ``value[0,1]``)
    subpolicies: dict | None  # metrics.json's "subpolicies"
    metrics: dict  # the whole metrics.json
    curves: dict  # {mode: (x, returns)} from curves.csv, empty if absent
    config: dict | None  # the flattened .hydra/config.yaml, None if absent or unreadable


class NoRunsError(BlendError):
    """The folder holds no readable ``metrics.json``."""


def _read_curves(path: Path) -> dict:
    curves: dict[str, tuple[list, list]] = {}
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        if len(header) != 3 or header[0] != "mode" or header[2] != "return":
            raise ValueError(f"unexpected header {header}")
        for mode, x, y in reader:
            xs, ys = curves.setdefault(mode, ([], []))
            xs.append(float(x))
            ys.append(float(y))
    return {m: (np.asarray(x), np.asarray(y)) for m, (x, y) in curves.items()}


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _read_config(run_dir: Path):
    path = run_dir / ".hydra" / "config.yaml"
    if not path.is_file():
        return None
    import yaml
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from blend_rl.config import load_saved_config

    try:
        return _flat(OmegaConf.to_container(load_saved_config(path), resolve=True))  # resolvers: left as text
    except (OSError, ValueError, OmegaConfBaseException, yaml.YAMLError):  # costs only the config comparison
        return None


_REQUIRED = ("algo", "env", "seed", "optimal_return", "budget", "modes")


def _labels(modes, config: dict | None, metrics: dict) -> dict:
    """``{mode: label}``: each mode under its :func:`~blend_rl.shaping.modes.variant_label` for the run's shaping
    options (``.hydra/config.yaml``; without one, ``metrics.json``'s ``entropy_correction``), so that runs differing
    in them are different rows of the report, not seeds of one."""
    if config is not None:
        shaping = {k: config.get(f"shaping.{k}") for k in ("entropy_correction", "weights", "scale_fade")}
    else:
        shaping = {"entropy_correction": metrics.get("entropy_correction")}
    return {m: variant_label(m, shaping) for m in modes}


def _collect(root) -> tuple[list[Run], list[str]]:
    root = Path(root)
    runs, skipped = [], []
    found = sorted(root.rglob("metrics.json"))
    run_dirs = {p.parent for p in found}
    for path in found:
        run_dir = path.parent
        # A run nested inside another run (the sub-policies and per-mode runs of experiment=taxi_blend_neural) is
        # already summarised by its parent's metrics.json: counting it again would double its samples.
        if any(parent in run_dirs for parent in run_dir.parents):
            continue
        if (run_dir / "FAILED").is_file():  # blend_rl.run_folder.mark_failed: the run did not finish
            first = next(iter((run_dir / "FAILED").read_text().splitlines()), "")
            skipped.append(f"{run_dir}: failed run ({first[:200]}); remove it with `rm -r {run_dir}`")
            continue
        try:
            metrics = json.loads(path.read_text())
            missing = [k for k in _REQUIRED if k not in metrics]
            if missing:
                raise ValueError(f"missing keys {missing}")
        except (OSError, ValueError) as exc:
            skipped.append(f"{run_dir}: unreadable metrics.json ({exc})")
            continue
        if metrics.get("status") == "preempted":
            skipped.append(
                f"{run_dir}: stopped before the end (status preempted); finish it with "
                f"`python train.py resume={run_dir}`"
            )
            continue
        curves, curve_problem = {}, None
        if (run_dir / "curves.csv").is_file():
            try:
                curves = _read_curves(run_dir / "curves.csv")
            except (OSError, ValueError) as exc:
                curve_problem = f"unreadable curves.csv ({exc})"
        else:
            curve_problem = "no curves.csv"
        if curve_problem:
            skipped.append(f"{run_dir}: {curve_problem}; its curves are left out of the plot")
        config = _read_config(run_dir)
        label = _labels(metrics["modes"], config, metrics)
        runs.append(
            Run(
                run_dir=run_dir,
                algo=str(metrics["algo"]),
                env=str(metrics["env"]),
                seed=int(metrics["seed"]),
                x_unit=metrics.get("x_unit", "steps"),
                optimal_return=None if metrics["optimal_return"] is None else float(metrics["optimal_return"]),
                subreward=metrics.get("subreward"),
                budget=int(metrics["budget"]),
                modes={label[m]: e for m, e in metrics["modes"].items()},
                subpolicies=metrics.get("subpolicies"),
                metrics=metrics,
                curves={label.get(m, m): c for m, c in curves.items()},
                config=config,
            )
        )
    for marker in sorted(root.rglob("FAILED")):  # failed before writing any metrics.json
        if marker.parent not in run_dirs and not any(p in run_dirs for p in marker.parent.parents):
            first = next(iter(marker.read_text().splitlines()), "")
            skipped.append(f"{marker.parent}: failed run ({first[:200]}); remove it with `rm -r {marker.parent}`")
    runs.sort(key=lambda r: (r.algo, r.env, r.seed, str(r.run_dir)))
    return runs, skipped


def collect_runs(root) -> list[Run]:
    """Every run below ``root``: one :class:`Run` per folder holding a ``metrics.json``, sorted by (algo, env, seed).

    Unreadable ``metrics.json`` files are skipped with a warning on stderr.
    """
    runs, skipped = _collect(root)
    for line in skipped:
        print(f"warning: {line}", file=sys.stderr)
    return runs


def _resolve_run_folder(p, run: Run, root: Path | None):
    """The folder ``p`` (as written in a run's config) that holds a ``metrics.json``, or None."""
    p = Path(str(p)).expanduser()
    if p.is_absolute():
        cands = [p]
    else:
        cands = [Path.cwd() / p]
        hydra_cwd = _hydra_cwd(run.run_dir)
        if hydra_cwd:
            cands.insert(0, Path(hydra_cwd) / p)
        cands += [a / p for a in [run.run_dir, *run.run_dir.parents]]
        if root is not None:
            cands.append(root / p)
    return next((c for c in cands if (c / "metrics.json").is_file()), None)


def _shown(path: Path) -> str:
    """``path`` as the report prints it: relative to the working directory when below it."""
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _hydra_cwd(run_dir: Path):
    path = run_dir / ".hydra" / "hydra.yaml"
    if not path.is_file():
        return None
    try:
        import yaml

        return ((yaml.safe_load(path.read_text()) or {}).get("hydra", {}).get("runtime", {}) or {}).get("cwd")
    except (OSError, ValueError, AttributeError, yaml.YAMLError):
        return None
