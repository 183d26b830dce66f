"""Aggregate Taxi blending runs into a markdown report with learning-curve and policy-map plots.

``python -m blend_rl.report <multirun folder> [--out DIR] [--passenger R] [--destination B] [--f1-levels 0.9 0.95]``
``python -m blend_rl.report compare <round A> <round B> [--mode none] [--labels A B]`` (:func:`compare_rounds`)

Every folder below ``<multirun folder>`` that holds a ``metrics.json`` (written by ``experiment=taxi_blend``) is one
run; runs are grouped by ``(algo, env)``. Per group the report gives, for every mode, steps to 99 % / 95 % of the
optimal return, AUC and final return (mean and IQM with 95 % percentile-bootstrap CIs over seeds), the paired ratio
of each mode's steps-to-threshold to ``none``'s, the best blending mode, learning curves
(``curves_<algo>_<env>.png``) and greedy-policy maps of the first seed (``policy_map_<algo>_<env>.png``).

Neural runs (``experiment=sac_gym``: ``optimal_return`` null, ``x_unit`` frames, one mode per run folder) are paired
across folders by seed; their groups skip the optimum-based thresholds and policy maps, and list the sub-policies'
own training frames (from ``.hydra/config.yaml`` ``shaping.subpolicies``, or the ``subpolicies.runs`` of a blend
experiment's ``metrics.json``) separately. Every group, Taxi included, also gets the threshold-free x to reach the
final return of the same seed's ``none`` run, with its paired ratio.

Statistics:

* IQM is the interquartile mean, ``scipy.stats.trim_mean(x, 0.25)``: with fewer than 4 seeds it trims nothing and
  equals the mean.
* CIs are 95 % percentile bootstraps (``scipy.stats.bootstrap``, 10 000 resamples, fixed seed) over seeds; with a
  handful of seeds they are too narrow, and with fewer than 2 seeds none is given.
* A paired ratio gets a verdict (``faster`` / ``slower`` / ``no clear difference``, "CI excludes 1") only from at
  least :data:`MIN_VERDICT_SEEDS` (5) paired seeds; with fewer, its ratio and CI are shown and the verdict says how
  many seeds there are and that they are too few.
* A threshold never reached within the run's ``budget`` (``null`` in ``metrics.json``) is *censored* at the budget:
  it counts as ``budget`` in means and ratios and every number it enters is marked as a bound (``≥``), never
  dropped. The IQM stays exact while the censored seeds are all among the trimmed top quarter.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import pickle
import re
import sys
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy import stats

from blend_rl.curves import steps_to, threshold
from blend_rl.errors import BlendError
from blend_rl.run_folder import atomic_write, atomic_write_text, disk_error_line
from blend_rl.shaping.modes import REGISTRY as MODE_REGISTRY

MODE_ORDER = tuple(MODE_REGISTRY)  # the registry's order: none, potentials, rewards, warm starts, zero-shot
ZERO_SHOT = tuple(m for m, e in MODE_REGISTRY.items() if e.kind == "zero_shot")
F1_LEVELS = (0.9, 0.95)  # drumming runs: validation F1 milestones reported by default (the 0.9 and 0.95)
BLEND_MODES = tuple(m for m, e in MODE_REGISTRY.items() if e.kind in ("potential", "reward"))
THRESHOLDS = (("steps_to_99pct", 0.99, "99 %"), ("steps_to_95pct", 0.95, "95 %"))
CONFIDENCE = 0.95
N_RESAMPLES = 10_000
IQM_TRIM = 0.25
BOOT_SEED = 0
#: Paired seeds a ratio needs before the report draws a verdict from it (faster / slower, "CI excludes 1").
MIN_VERDICT_SEEDS = 5
ZOOM_BELOW, ZOOM_ABOVE = 250.0, 10.0  # zoomed curve panel: y in [optimal - 250, optimal + 10]
LOCATIONS = {"R": 0, "G": 1, "Y": 2, "B": 3}
LOCATION_CELLS = ((0, 0), (0, 4), (4, 0), (4, 3))
IN_TAXI = 4
# Config keys that may differ between the seeds of one group without making them different experiments.
_IGNORED_CONFIG_KEYS = ("seed", "progress", "threads", "device", "logger.")


class NoRunsError(BlendError):
    """The folder holds no readable ``metrics.json``."""


# --------------------------------------------------------------------------------------------------------------
# statistics
# --------------------------------------------------------------------------------------------------------------


def iqm(x) -> float:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    x = np.asarray(x, dtype=float)
    return float(stats.trim_mean(x, IQM_TRIM)) if len(x) else math.nan


def _mean_stat(x, axis=-1):
    return np.mean(x, axis=axis)


def _iqm_stat(x, axis=-1):
    return stats.trim_mean(x, IQM_TRIM, axis=axis)


def _ratio_stat(a, b, axis=-1):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.mean(a, axis=axis) / np.mean(b, axis=axis)


def bootstrap_ci(samples, statistic=_mean_stat, *, paired: bool = False, confidence: float = CONFIDENCE,
                 n_resamples: int = N_RESAMPLES, seed: int = BOOT_SEED, axis: int = -1) -> tuple:
    """95 % percentile-bootstrap CI of ``statistic`` (``statistic(*samples, axis=...)``) over the samples' ``axis``.

    ``samples`` is one array or a tuple of arrays (``paired=True`` resamples them together, e.g. per-seed pairs).
    Returns ``(low, high)``: NaNs with fewer than 2 samples, and the statistic itself twice when every sample is
    constant (the bootstrap distribution is a point).
    """
    if isinstance(samples, np.ndarray) or not isinstance(samples, (tuple, list)) or np.ndim(samples[0]) == 0:
        samples = (samples,)
    samples = tuple(np.asarray(s, dtype=float) for s in samples)
    n = samples[0].shape[axis]
    if n < 2:
        shape = np.delete(samples[0].shape, axis % samples[0].ndim) if samples[0].ndim > 1 else ()
        nan = np.full(shape, math.nan) if len(shape) else math.nan
        return nan, nan
    if all(np.all(np.ptp(s, axis=axis) == 0) for s in samples):
        value = statistic(*samples, axis=axis)
        return value, value
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.bootstrap(samples, statistic, paired=paired, vectorized=True, axis=axis,
                              confidence_level=confidence, n_resamples=n_resamples, method="percentile",
                              rng=np.random.default_rng(seed))
    lo, hi = res.confidence_interval
    if np.ndim(lo) == 0:
        return float(lo), float(hi)
    return np.asarray(lo), np.asarray(hi)


def summarize_values(values, budgets=None) -> dict:
    """Mean and IQM with bootstrap CIs of per-seed ``values``; ``None`` entries are censored at ``budgets``.

    Returns ``{"n", "n_reached", "values", "mean", "mean_ci", "iqm", "iqm_ci", "mean_bound", "iqm_bound"}``;
    ``*_bound`` is True when the number is only a lower bound because censored seeds enter it.
    """
    values = list(values)
    budgets = [None] * len(values) if budgets is None else list(budgets)
    n = len(values)
    reached = [v is not None for v in values]
    x = np.array([float(v) if v is not None else float(b) if b is not None else math.nan
                  for v, b in zip(values, budgets, strict=True)], dtype=float)
    n_cens = n - sum(reached)
    out = {"n": n, "n_reached": int(sum(reached)), "values": values,
           "mean": float(x.mean()) if n else math.nan, "iqm": iqm(x) if n else math.nan,
           "mean_bound": n_cens > 0, "iqm_bound": n_cens > int(IQM_TRIM * n)}
    out["mean_ci"] = bootstrap_ci(x, _mean_stat) if n else (math.nan, math.nan)
    out["iqm_ci"] = bootstrap_ci(x, _iqm_stat) if n else (math.nan, math.nan)
    return out


def paired_ratio(num, den, num_budgets, den_budgets) -> dict:
    """Ratio of means ``mean(num) / mean(den)`` over paired seeds, with a paired bootstrap CI.

    ``None`` entries are censored at their budget. With censored numerators the ratio is a lower bound
    (``kind="lower"``), with censored denominators an upper bound (``"upper"``), with both it is ``"unknown"``.
    ``verdict`` is what can honestly be concluded: ``faster`` / ``slower`` / ``no clear difference`` /
    ``inconclusive`` / ``no CI``, and none of these from fewer than :data:`MIN_VERDICT_SEEDS` paired seeds:
    then the verdict says ``too few seeds`` with their number, and ``excludes_one`` is None. ``per_seed``
    counts the seeds where the mode reached the threshold strictly earlier (``faster``, including seeds where only
    the mode reached it), later (``slower``), at the same point (``tie``), or where neither reached it
    (``unknown``).
    """
    a = np.array([b if v is None else v for v, b in zip(num, num_budgets, strict=True)], dtype=float)
    b = np.array([bb if v is None else v for v, bb in zip(den, den_budgets, strict=True)], dtype=float)
    c_num = sum(v is None for v in num)
    c_den = sum(v is None for v in den)
    n = len(a)
    ratio = float(_ratio_stat(a, b)) if n else math.nan
    lo, hi = bootstrap_ci((a, b), _ratio_stat, paired=True)
    kind = {(False, False): "exact", (True, False): "lower", (False, True): "upper"}.get((c_num > 0, c_den > 0),
                                                                                       "unknown")
    has_ci = n >= 2 and np.isfinite(lo) and np.isfinite(hi)
    excludes = bool(lo > 1 or hi < 1) if has_ci and n >= MIN_VERDICT_SEEDS else None
    if c_num == n and c_den == n:
        verdict = "no information (neither reached it in any seed)"
    elif n < MIN_VERDICT_SEEDS:
        verdict = (f"too few seeds for a verdict: {n} paired seed{'' if n == 1 else 's'} (at least "
                   f"{MIN_VERDICT_SEEDS} needed){'' if has_ci else '; no CI (< 2 seeds)'}")
    elif not has_ci:
        verdict = "no CI (< 2 seeds)"
    elif kind == "exact":
        verdict = "slower" if lo > 1 else "faster" if hi < 1 else "no clear difference"
    elif kind == "lower":
        verdict = "slower" if lo > 1 else "inconclusive (censored)"
    elif kind == "upper":
        verdict = "faster" if hi < 1 else "inconclusive (censored)"
    else:
        verdict = "inconclusive (both censored)"
    faster = slower = ties = unknown = 0
    for v, w in zip(num, den, strict=True):
        if v is None and w is None:
            unknown += 1
        elif v is not None and (w is None or v < w):
            faster += 1
        elif w is not None and (v is None or v > w):
            slower += 1
        else:
            ties += 1
    return {"ratio": ratio, "ci": (lo, hi), "n": n, "censored_num": c_num, "censored_den": c_den, "kind": kind,
            "excludes_one": excludes, "verdict": verdict,
            "per_seed": {"faster": faster, "slower": slower, "tie": ties, "unknown": unknown}}


# --------------------------------------------------------------------------------------------------------------
# reading runs
# --------------------------------------------------------------------------------------------------------------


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


def _collect(root) -> tuple[list[dict], list[str]]:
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
            skipped.append(f"{run_dir}: stopped before the end (status preempted); finish it with "
                           f"`python train.py resume={run_dir}`")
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
        runs.append({
            "run_dir": run_dir,
            "algo": str(metrics["algo"]),
            "env": str(metrics["env"]),
            "seed": int(metrics["seed"]),
            "x_unit": metrics.get("x_unit", "steps"),
            "optimal_return": None if metrics["optimal_return"] is None else float(metrics["optimal_return"]),
            "subreward": metrics.get("subreward"),
            "budget": int(metrics["budget"]),
            "modes": metrics["modes"],
            "subpolicies": metrics.get("subpolicies"),
            "metrics": metrics,
            "curves": curves,
            "config": _read_config(run_dir),
        })
    for marker in sorted(root.rglob("FAILED")):  # failed before writing any metrics.json
        if marker.parent not in run_dirs and not any(p in run_dirs for p in marker.parent.parents):
            first = next(iter(marker.read_text().splitlines()), "")
            skipped.append(f"{marker.parent}: failed run ({first[:200]}); remove it with `rm -r {marker.parent}`")
    runs.sort(key=lambda r: (r["algo"], r["env"], r["seed"], str(r["run_dir"])))
    return runs, skipped


def _seed_rows(runs: list[dict]) -> list[dict]:
    """Pair runs across folders by seed: ``[{"seed": s, "modes": {mode: run}}]``, sorted by seed.

    A mode's value for seed ``s`` comes from whichever folder holds that mode for ``s`` (a Taxi folder holds all
    modes, a neural one a single mode). A (seed, mode) met again in a later folder opens a further row of that
    seed, so that every folder still counts as one sample.
    """
    rows: list[dict] = []
    for r in runs:
        for mode in r["modes"]:
            row = next((w for w in rows if w["seed"] == r["seed"] and mode not in w["modes"]), None)
            if row is None:
                row = {"seed": r["seed"], "modes": {}}
                rows.append(row)
            row["modes"][mode] = r
    rows.sort(key=lambda w: w["seed"])  # stable: rows of one seed keep their folder order
    return rows


def _to_none_final(row: dict, mode: str):
    """``(x, budget)``: first x where ``mode``'s curve reaches the final return of the same seed's ``none`` run.

    ``x`` is None when never reached (censored at ``budget``); returns None when either curve is missing.
    """
    run, base = row["modes"].get(mode), row["modes"].get("none")
    if run is None or base is None or mode not in run["curves"] or "none" not in base["curves"]:
        return None
    x, y = run["curves"][mode]
    target = float(base["curves"]["none"][1][-1])
    return steps_to(x, y, target), run["budget"]


def _final_f1(run: dict, mode: str, scored: list[tuple[int, float]]) -> float:
    """The run's final validation F1: its ``metrics.json`` summary, else its last scored evaluation (nan: none)."""
    value = run["modes"][mode].get("final_f1")
    if value is None:
        value = scored[-1][1] if scored else math.nan
    return float(value)


def _best_by_f1(drum: dict, cands: list[str]) -> tuple[str, str]:
    """``(mode, key)``: the blending mode with the lowest (censored) mean frames to the highest validation-F1 level
    any of them reached (ties: more seeds reaching it, then the higher final F1); by final F1 when none reached any
    level (``key`` ``"final_f1"``)."""
    levels = sorted(drum, key=lambda k: float(k.removeprefix("frames_to_f1_")), reverse=True)
    for key in levels:
        summ = {m: drum[key][m]["summary"] for m in cands if m in drum[key]}
        reached = [m for m in summ if summ[m]["n_reached"] > 0]
        if reached:
            return min(reached, key=lambda m: (summ[m]["mean"], -summ[m]["n_reached"], -drum[key][m]["final_f1"])), key
    final = {m: drum[levels[0]][m]["final_f1"] for m in cands if m in drum[levels[0]]}
    return max(final, key=lambda m: final[m] if math.isfinite(final[m]) else -math.inf), "final_f1"  # ties: first


def collect_runs(root) -> list[dict]:
    """Every run below ``root``: one dict per folder holding a ``metrics.json``, sorted by (algo, env, seed).

    Keys: ``run_dir`` (Path), ``algo``, ``env``, ``seed``, ``x_unit``, ``optimal_return``, ``budget``, ``modes``
    (``metrics.json``'s per-mode entries), ``subpolicies``, ``metrics`` (the whole file), ``curves``
    (``{mode: (x, returns)}`` from ``curves.csv``, empty if absent) and ``config`` (the flattened
    ``.hydra/config.yaml`` or None). Unreadable ``metrics.json`` files are skipped with a warning on stderr.
    """
    runs, skipped = _collect(root)
    for line in skipped:
        print(f"warning: {line}", file=sys.stderr)
    return runs


# --------------------------------------------------------------------------------------------------------------
# aggregation
# --------------------------------------------------------------------------------------------------------------


def _ordered_modes(modes) -> list[str]:
    modes = set(modes)
    return [m for m in MODE_ORDER if m in modes] + sorted(modes - set(MODE_ORDER))


def _curve_stack(runs, mode):
    """``(x, Y)`` with one row of ``Y`` per run having the mode; interpolated onto a common grid if needed."""
    pairs = [r["curves"][mode] for r in runs if mode in r["curves"]]
    if not pairs:
        return None, None, False
    x0 = pairs[0][0]
    if all(len(x) == len(x0) and np.array_equal(x, x0) for x, _ in pairs):
        return x0, np.stack([y for _, y in pairs]), False
    x_max = min(x[-1] for x, _ in pairs)
    grid = np.unique(np.concatenate([x[x <= x_max] for x, _ in pairs]))
    return grid, np.stack([np.interp(grid, x, y) for x, y in pairs]), True


def _resolve_run_folder(p, run: dict, root: Path | None):
    """The folder ``p`` (as written in a run's config) that holds a ``metrics.json``, or None."""
    p = Path(str(p)).expanduser()
    if p.is_absolute():
        cands = [p]
    else:
        cands = [Path.cwd() / p]
        hydra_cwd = _hydra_cwd(run["run_dir"])
        if hydra_cwd:
            cands.insert(0, Path(hydra_cwd) / p)
        cands += [a / p for a in [run["run_dir"], *run["run_dir"].parents]]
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


_SUBPOLICY_KEYS = ("shaping.modes", "shaping.subpolicies", "shaping.zero_reward")


def _neural_subpolicies(runs: list[dict], root: Path | None = None) -> dict:
    """Sub-policies' own training cost from the runs' ``.hydra/config.yaml`` (``shaping.subpolicies``).

    Returns ``{"known": bool, "reason", "folders": [{"path", "name", "budget", "x_unit"}], "total", "x_unit"}``:
    ``total`` sums the ``budget`` of every distinct sub-policy run folder named by any run of the group.
    """
    lists, reasons = [], []
    for r in runs:
        if set(r["modes"]) <= {"none"}:  # learning from scratch uses no sub-policy
            continue
        nested = (r.get("subpolicies") or {}).get("runs")
        if nested:  # a blend experiment's metrics.json names the sub-policy runs of all its modes
            lists.append((r, list(nested.values())))
            continue
        cfg = r["config"]
        if cfg is None:
            reasons.append(f"no readable .hydra/config.yaml in `{r['run_dir']}`")
            continue
        sub = cfg.get("shaping.subpolicies")
        if isinstance(sub, str):
            sub = [sub]
        if not sub:
            reasons.append(f"`shaping.subpolicies` is empty in `{r['run_dir']}`")
            continue
        lists.append((r, list(sub)))
    if not lists:
        return {"known": False, "reason": "; ".join(reasons) or "no run of this group uses sub-policies",
                "folders": [], "total": None, "x_unit": None}
    folders, seen = [], {}
    for r, sub in lists:
        for p in sub:
            found = _resolve_run_folder(p, r, root)
            if found is None:
                reasons.append(f"sub-policy folder `{p}` (from `{r['run_dir']}`) has no reachable metrics.json")
                continue
            key = found.resolve()
            seen[key] = seen.get(key, 0) + 1
            if seen[key] > 1:
                continue
            try:
                m = json.loads((found / "metrics.json").read_text())
                budget = int(m["budget"])
            except (OSError, ValueError, KeyError, TypeError) as exc:
                reasons.append(f"`{found}/metrics.json` has no readable budget ({exc})")
                continue
            folders.append({"path": _shown(found), "name": m.get("subreward") or found.name, "budget": budget,
                            "x_unit": m.get("x_unit", "frames")})
    known = not reasons and bool(folders)
    units = sorted({f["x_unit"] for f in folders})
    return {"known": known, "reason": "; ".join(reasons), "folders": folders, "users": max(seen.values(), default=0),
            "total": sum(f["budget"] for f in folders) if known else None,
            "x_unit": units[0] if len(units) == 1 else "/".join(units) or None}


_NO_F1 = object()  # a run without validation F1 figures (not a drumming run)


def _f1_evals(run: dict, mode: str, root: Path | None = None) -> list[tuple[int, float]]:
    """``[(frames, validation F1)]`` of ``mode`` in ``run``, from its stored evaluations (empty: none stored).

    A one-mode neural run stores its own; a blend experiment's folder names its nested run per mode
    (``metrics.json`` ``runs``), whose evaluations are read.
    """
    metrics = run["metrics"]
    evals = metrics.get("evals") if len(run["modes"]) == 1 else None
    nested = (metrics.get("runs") or {}).get(mode)
    if evals is None and nested is not None:
        folder = _resolve_run_folder(nested, run, root) or _resolve_run_folder(Path("modes") / mode, run, None)
        if folder is not None:
            try:
                evals = json.loads((folder / "metrics.json").read_text()).get("evals")
            except (OSError, ValueError):
                evals = None
    return [(int(e["frames"]), float(e["f1"])) for e in evals or [] if e.get("f1") is not None]


def _frames_to_f1(run: dict, mode: str, level: float, scored: list[tuple[int, float]]):
    """Frames at which ``mode``'s validation F1 in ``run`` first reached ``level`` (None: never).

    Read off the stored evaluations ``scored`` (:func:`_f1_evals`); falls back to the ``frames_to_f1_<level>``
    summary when there are none, and returns :data:`_NO_F1` when neither holds F1 figures (not a drumming run).
    """
    if scored:
        return next((x for x, f1 in scored if f1 >= level), None)
    key = f"frames_to_f1_{level:g}"
    entry = run["modes"][mode]
    return entry[key] if key in entry else _NO_F1


def _f1_curves(evals: dict, modes: list[str]) -> dict:
    """``{mode: {"x", "runs", "mean", "lo", "hi"}}``: validation F1 per evaluation over seeds (drumming runs).

    ``evals``: ``{(seed row, mode): [(frames, F1)]}`` in row order (:func:`_f1_evals`). A zero-shot mode (one
    evaluation) is drawn flat over the others' x range; seeds whose evaluation points differ from the first seed's
    are left out rather than interpolated (F1 is not a smooth curve)."""
    per_mode = {m: [c for (_, mode), c in evals.items() if mode == m] for m in modes}
    per_mode = {m: [c for c in cs if c] for m, cs in per_mode.items()}
    learned = [cs[0] for m, cs in per_mode.items() if cs and m not in ZERO_SHOT and len(cs[0]) > 1]
    if not learned:
        return {}
    grid = np.array([x for x, _ in learned[0]], dtype=float)
    out = {}
    for mode, cs in per_mode.items():
        if mode in ZERO_SHOT:
            ys = [np.full(len(grid), c[0][1]) for c in cs]
        else:
            ys = [np.array([f for _, f in c]) for c in cs if [x for x, _ in c] == list(grid)]
        if not ys:
            continue
        Y = np.stack(ys)
        lo, hi = bootstrap_ci(Y, _mean_stat, axis=0)
        out[mode] = {"x": grid, "runs": Y, "mean": Y.mean(0), "lo": np.asarray(lo), "hi": np.asarray(hi)}
    return out


def _group(runs: list[dict], root: Path | None = None, f1_levels=F1_LEVELS) -> dict:
    first = runs[0]
    notes = []
    seeds = [r["seed"] for r in runs]
    rows = _seed_rows(runs)
    row_seeds = [w["seed"] for w in rows]
    if len(set(row_seeds)) < len(row_seeds):
        dup = sorted({s for s in row_seeds if row_seeds.count(s) > 1})
        notes.append(f"seed(s) {dup} appear in more than one run folder; every folder counts as one sample.")
    budgets = sorted({r["budget"] for r in runs})
    if len(budgets) > 1:
        notes.append(f"runs have different budgets {budgets}; never-reached values are censored at each run's own "
                     f"budget.")
    known = [r["optimal_return"] for r in runs if r["optimal_return"] is not None]
    optimum = first["optimal_return"]
    if known and len(known) < len(runs):
        notes.append("some runs of this group give an optimal return and some do not: it is treated as unknown.")
        optimum = None
    else:
        optima = sorted({round(v, 9) for v in known})
        if len(optima) > 1:
            notes.append(f"runs disagree on the optimal return {optima}; the first run's is used.")
    configs = [r for r in runs if r["config"] is not None]
    if len(configs) > 1:
        keys = sorted(set().union(*(r["config"] for r in configs)))

        def _differs(k, rs):
            return len({json.dumps(r["config"].get(k), sort_keys=True, default=str) for r in rs}) > 1

        differ = [k for k in keys if not k.startswith((*_IGNORED_CONFIG_KEYS, "hydra", "shaping."))
                  and _differs(k, configs)]
        # shaping.* may differ between the folders of different modes (one mode per neural folder): compare it
        # only between folders holding the same modes.
        by_modes: dict[tuple, list] = {}
        for r in configs:
            by_modes.setdefault(tuple(sorted(r["modes"])), []).append(r)
        # The sub-policy folders differ by nature (one set per seed, or one shared set): the sub-policy line says
        # which, so they are no config difference.
        differ += sorted({k for rs in by_modes.values() if len(rs) > 1 for k in keys
                          if k.startswith("shaping.") and k not in _SUBPOLICY_KEYS and _differs(k, rs)})
        if differ:
            notes.append("runs of this group differ in config key(s) " + ", ".join(f"`{k}`" for k in differ)
                         + " besides the seed: they are pooled as if they were seeds of one experiment.")
    modes = _ordered_modes(m for r in runs for m in r["modes"])
    thresholds = THRESHOLDS if optimum is not None else ()

    per_mode = {}
    for mode in modes:
        rs = [w["modes"][mode] for w in rows if mode in w["modes"]]
        entry = {"n": len(rs)}
        for key, _, _ in thresholds:
            entry[key] = summarize_values([r["modes"][mode].get(key) for r in rs], [r["budget"] for r in rs])
        entry["auc"] = summarize_values([r["modes"][mode]["auc"] for r in rs])
        entry["final_return"] = summarize_values([r["modes"][mode]["final_return"] for r in rs])
        gaps = [r["modes"][mode]["potential_gap"] for r in rs if "potential_gap" in r["modes"][mode]]
        if gaps:
            entry["potential_gap"] = float(np.mean(gaps))
        per_mode[mode] = entry

    ratios = {}
    if "none" in modes:
        for key, _, _ in thresholds:
            ratios[key] = {}
            for mode in modes:
                if mode == "none":
                    continue
                ws = [w for w in rows if mode in w["modes"] and "none" in w["modes"]]
                if not ws:
                    continue
                ratios[key][mode] = paired_ratio([w["modes"][mode]["modes"][mode].get(key) for w in ws],
                                                 [w["modes"]["none"]["modes"]["none"].get(key) for w in ws],
                                                 [w["modes"][mode]["budget"] for w in ws],
                                                 [w["modes"]["none"]["budget"] for w in ws])

    # Threshold-free: x to reach the final return of the same seed's `none` run.
    to_none = {}
    if "none" in modes:
        for mode in modes:
            pairs = [(w, _to_none_final(w, mode)) for w in rows]
            pairs = [(w, v) for w, v in pairs if v is not None]
            if not pairs:
                continue
            vals = [v for _, (v, _) in pairs]
            budg = [b for _, (_, b) in pairs]
            entry = {"seeds": [w["seed"] for w, _ in pairs], "summary": summarize_values(vals, budg)}
            if mode != "none":
                base = [_to_none_final(w, "none") for w, _ in pairs]
                entry["ratio"] = paired_ratio(vals, [v for v, _ in base], budg, [b for _, b in base])
            else:  # seeds whose return is already at its final value at the first evaluation (e.g. an idle arm)
                entry["at_first_eval"] = sum(v is not None and v <= w["modes"]["none"]["curves"]["none"][0][0]
                                             for w, (v, _) in pairs)
            to_none[mode] = entry

    # Drumming runs: frames to reach validation F1 levels (from each run's evaluations), paired vs none.
    drum = {}
    # every (seed, mode)'s evaluations, read once (a blend folder's are in its nested runs' metrics.json)
    evals = {(i, m): _f1_evals(w["modes"][m], m, root) for i, w in enumerate(rows) for m in w["modes"]}
    for level in f1_levels:
        key = f"frames_to_f1_{level:g}"
        reach = {(i, m): _frames_to_f1(w["modes"][m], m, level, evals[i, m]) for i, w in enumerate(rows)
                 for m in w["modes"]}
        reach = {k: v for k, v in reach.items() if v is not _NO_F1}
        if not reach:
            continue
        drum[key] = {}
        for mode in modes:
            ws = [(i, w) for i, w in enumerate(rows) if (i, mode) in reach]
            if not ws:
                continue
            vals = [reach[i, mode] for i, _ in ws]
            budg = [w["modes"][mode]["budget"] for _, w in ws]
            entry = {"summary": summarize_values(vals, budg),
                     "final_f1": float(np.mean([_final_f1(w["modes"][mode], mode, evals[i, mode]) for i, w in ws]))}
            base = [(i, w) for i, w in ws if (i, "none") in reach]
            if mode != "none" and base:
                entry["ratio"] = paired_ratio([reach[i, mode] for i, _ in base], [reach[i, "none"] for i, _ in base],
                                              [w["modes"][mode]["budget"] for _, w in base],
                                              [w["modes"]["none"]["budget"] for _, w in base])
            drum[key][mode] = entry

    curves, regridded = {}, False
    for mode in modes:
        x, Y, interp = _curve_stack(runs, mode)
        if x is None:
            continue
        regridded |= interp
        lo, hi = bootstrap_ci(Y, _mean_stat, axis=0)
        curves[mode] = {"x": x, "runs": Y, "mean": Y.mean(0), "lo": np.asarray(lo), "hi": np.asarray(hi)}
    if regridded:
        notes.append("the runs' evaluation grids differ: curves were linearly interpolated onto a common grid up "
                     "to the shortest run.")
    identical = bool(curves) and all(len(c["runs"]) > 1 and np.all(np.ptp(c["runs"], axis=0) == 0)
                                     for c in curves.values())
    if identical:
        notes.append(f"all {len(runs)} runs give identical curves: the seed changes nothing for `{first['algo']}` "
                     f"here (deterministic), so the CIs collapse to a point and the seeds are not independent "
                     f"samples.")

    # Best blending mode: lowest (censored) mean steps to 99 %, ties broken by more seeds reaching it, then AUC.
    # Without an optimum: lowest (censored) mean x to reach none's final return, same tie-breaks. Drumming runs are
    # judged by their task's own measure instead (frames to validation F1): their return can be highest at frame 0,
    # where an untrained arm stays still and pays no effort cost, so frames to a return level say little there.
    cands = [m for m in BLEND_MODES if m in per_mode]
    best = best_by = None
    if cands and drum:
        best, best_by = _best_by_f1(drum, cands)
    elif cands:
        if optimum is not None:
            key, summ = "steps_to_99pct", {m: per_mode[m]["steps_to_99pct"] for m in cands}
        else:
            key, summ = "to_none_final", {m: to_none[m]["summary"] for m in cands if m in to_none}
        reached = [m for m in summ if summ[m]["n_reached"] > 0]
        if reached:
            best = min(reached, key=lambda m: (summ[m]["mean"], -summ[m]["n_reached"], -per_mode[m]["auc"]["mean"]))
            best_by = key
        else:
            best = max(cands, key=lambda m: per_mode[m]["auc"]["mean"])
            best_by = "auc"
    neural = optimum is None
    return {
        "algo": first["algo"], "env": first["env"], "subreward": first.get("subreward"),
        "x_unit": first["x_unit"], "n_runs": len(runs), "n_rows": len(rows),
        "seeds": seeds, "n_seeds": len(set(seeds)), "optimal_return": optimum,
        "budgets": budgets, "modes": modes, "stats": per_mode, "ratios": ratios, "to_none_final": to_none,
        "drum": drum, "f1_levels": tuple(f1_levels) if drum else (),
        "f1_curves": _f1_curves(evals, modes) if drum else {},
        "curves": curves, "best_blend": best, "best_by": best_by, "notes": notes, "runs": runs, "rows": rows,
        "first_run": min(runs, key=lambda r: (not (r["run_dir"] / "subpolicies.pt").is_file(), r["seed"],
                                              str(r["run_dir"]))),
        # single-mode folders: the `none` ones name no sub-policies, the shaped ones of the same sweep do
        "subpolicies": next((r["subpolicies"] for r in runs if r["subpolicies"]), None), "taxi": not neural,
        "subpolicy_cost": _neural_subpolicies(runs, root) if neural else None,
    }


def aggregate(runs: list[dict], root=None, f1_levels=F1_LEVELS) -> list[dict]:
    """Group ``runs`` (from :func:`collect_runs`) by ``(algo, env)`` and compute every statistic of the report.

    Runs trained on a sub-reward (``metrics.json`` ``subreward``, neural sub-policies) form groups of their own.
    Within a group the per-seed table pairs folders by seed (:func:`_seed_rows`): a Taxi folder holds every mode,
    a neural folder one. ``root`` (the multirun folder) is one more place to resolve relative sub-policy paths.

    Returns one dict per group, sorted by (algo, env), with keys ``algo``, ``env``, ``subreward``, ``x_unit``,
    ``n_runs`` (folders), ``n_rows`` (per-seed rows: samples per mode), ``seeds``, ``n_seeds``,
    ``optimal_return`` (None when unknown), ``budgets``, ``modes`` (ordered),
    ``stats`` (``{mode: {"steps_to_99pct", "steps_to_95pct", "auc", "final_return": summary}}``, summaries as in
    :func:`summarize_values`; no ``steps_to_*`` without an optimum), ``ratios``
    (``{"steps_to_99pct"|"steps_to_95pct": {mode: paired_ratio}}`` against ``none``; empty without an optimum),
    ``to_none_final`` (``{mode: {"seeds", "summary", "ratio"}}``: x to reach the same seed's ``none`` final
    return, censored at the budget; ``ratio`` vs ``none``'s own, absent for ``none``), ``curves``
    (``{mode: {"x", "runs", "mean", "lo", "hi"}}``), ``best_blend`` and ``best_by`` (``"steps_to_99pct"``,
    ``"to_none_final"`` without an optimum, or ``"auc"`` when no blending mode reached it), ``notes`` (oddities
    found), ``runs``, ``rows`` (the per-seed pairing), ``first_run`` (the lowest-seed run holding sub-policies,
    used for the policy map), ``taxi`` (optimum known: tabular Taxi) and ``subpolicy_cost`` (neural groups: see
    :func:`_neural_subpolicies`).
    """
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in runs:  # a run trained on a sub-reward (a neural sub-policy) is not a seed of the full-reward group
        groups.setdefault((r["algo"], r["env"], r.get("subreward") or ""), []).append(r)
    return [_group(groups[k], None if root is None else Path(root), f1_levels) for k in sorted(groups)]


# --------------------------------------------------------------------------------------------------------------
# plots
# --------------------------------------------------------------------------------------------------------------

_COLORS = {"none": "tab:gray", "value": "tab:blue", "value_corrected": "tab:orange", "log_policy": "tab:green",
           "advantage": "tab:olive", "q_init": "tab:red", "q_sum": "tab:purple", "max_q": "tab:pink",
           "gpi": "tab:brown"}


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name)


def plot_curves(group: dict, path) -> Path:
    """Mean return per mode vs x with a 95 % bootstrap band: full range (symlog) and zoom near the optimum."""
    from matplotlib.figure import Figure

    path = Path(path)
    opt = group["optimal_return"]
    if opt is None:
        return _plot_curves_unknown_optimum(group, path)
    thr = threshold(opt, 0.99)
    fig = Figure(figsize=(12, 5.0), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, zoom in zip(axes, (False, True), strict=True):
        drawn = {}
        for mode, c in group["curves"].items():
            same = next((m for m, (x, y) in drawn.items()
                         if np.array_equal(x, c["x"]) and np.allclose(y, c["mean"], rtol=0, atol=1e-9)), None)
            drawn[mode] = (c["x"], c["mean"])
            style = (0, (4, 3)) if same else ":" if mode in ZERO_SHOT else "-"
            color = _COLORS.get(mode)
            ax.plot(c["x"], c["mean"], ls=style, color=color, lw=1.8, label=f"{mode} (= {same})" if same else mode)
            if np.all(np.isfinite(c["lo"])):
                ax.fill_between(c["x"], c["lo"], c["hi"], color=color, alpha=0.2, lw=0)
        ax.axhline(opt, color="k", ls="--", lw=1, label=f"optimal ({opt:.2f})")
        ax.axhline(thr, color="0.45", ls="--", lw=1, label=f"99 % threshold ({thr:.2f})")
        ax.set_xlabel(group["x_unit"])
        ax.grid(alpha=0.3)
        if zoom:
            ax.set_ylim(opt - ZOOM_BELOW, opt + ZOOM_ABOVE)
            ax.set_title(f"zoom: y clipped to [optimal − {ZOOM_BELOW:.0f}, optimal + {ZOOM_ABOVE:.0f}]")
        else:
            ax.set_yscale("symlog", linthresh=10)
            top = max(max(float(np.max(c["hi"] if np.all(np.isfinite(c["hi"])) else c["mean"]))
                          for c in group["curves"].values()), opt)
            ax.set_ylim(top=top + 0.5 * abs(top) + 10)
            ax.set_title("full range (symlog y, linear in [−10, 10])")
            ax.set_ylabel("expected return (greedy policy)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 9), fontsize=9)
    fig.suptitle(f"{group['algo']} on {group['env']}: mean over {group['n_rows']} run(s), "
                 f"95 % bootstrap band")
    with atomic_write(path) as tmp:  # whole or absent (a full disk leaves no cut PNG)
        fig.savefig(tmp, dpi=110)
    return path


def _plot_curves_unknown_optimum(group: dict, path: Path) -> Path:
    """One linear panel, y range from the data, no optimal line (neural runs: the optimum is unknown)."""
    return _plot_mean_curves(group, group["curves"], path, "mean evaluation return (deterministic policy)",
                             "mean over seeds, 95 % bootstrap band (optimum unknown)")


def plot_f1_curves(group: dict, path) -> Path:
    """Drumming groups: mean validation onset F1 per mode vs frames with a 95 % bootstrap band."""
    return _plot_mean_curves(group, group["f1_curves"], Path(path), "validation onset F1 (deterministic policy)",
                             "validation onset F1, mean over seeds, 95 % bootstrap band", ylim=(0.0, 1.0),
                             levels=group.get("f1_levels", ()))


def _plot_mean_curves(group: dict, curves: dict, path: Path, ylabel: str, title: str, *, ylim=None,
                      levels=()) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 5.0), layout="constrained")
    ax = fig.subplots()
    lows, highs = [], []
    for mode, c in curves.items():
        color = _COLORS.get(mode)
        n = c["runs"].shape[0]
        ax.plot(c["x"], c["mean"], ls=":" if mode in ZERO_SHOT else "-", color=color, lw=1.8,
                label=f"{mode} ({n} seed{'s' if n != 1 else ''})")
        band = np.all(np.isfinite(c["lo"]))
        if band:
            ax.fill_between(c["x"], c["lo"], c["hi"], color=color, alpha=0.2, lw=0)
        lows.append(float(np.min(c["lo"] if band else c["mean"])))
        highs.append(float(np.max(c["hi"] if band else c["mean"])))
    for level in levels:
        ax.axhline(level, color="0.45", ls="--", lw=1)
    if ylim is not None:
        ax.set_ylim(*ylim)
    elif lows:
        lo, hi = min(lows), max(highs)
        pad = 0.05 * (hi - lo) if hi > lo else max(1.0, 0.05 * abs(hi))
        ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel(group["x_unit"])
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)
    fig.suptitle(f"{group['algo']} on {group['env']}: {title}")
    with atomic_write(path) as tmp:  # whole or absent (a full disk leaves no cut PNG)
        fig.savefig(tmp, dpi=110)
    return path


def _map_walls():
    """``{(row, col, action)}`` moves blocked by the Taxi-v4 map (interior walls and the grid's edge)."""
    from gymnasium.envs.toy_text.taxi import MAP

    blocked = set()
    for r in range(5):
        line = MAP[r + 1]
        for c in range(5):
            if r == 4:
                blocked.add((r, c, 0))
            if r == 0:
                blocked.add((r, c, 1))
            if c == 4 or line[2 * c + 2] == "|":
                blocked.add((r, c, 2))
            if c == 0 or line[2 * c] == "|":
                blocked.add((r, c, 3))
    return blocked


@lru_cache(maxsize=1)
def _illegal_table():
    """``(S, A)`` bool: pick-up/drop-off that Taxi-v4 punishes as illegal (from the exact model)."""
    from blend_rl.envs.taxi import build_taxi_model

    model = build_taxi_model(1.0)
    return (model.terms["illegal"][:, :, 0] != 0).numpy()


def _policy_tables(run: dict):
    """``[(label, (S, A) Q-table, return or None)]``: sub-policies, their Q-sum and the blended composite."""
    import torch

    from blend_rl.tabular.store import COMPOSITE_FILE, SUBPOLICY_FILE, load_composite

    run_dir = run["run_dir"]
    tables, missing = [], []
    sub_ret = (run.get("subpolicies") or {}).get("returns", {})
    modes = run["modes"]
    if (run_dir / SUBPOLICY_FILE).is_file():
        data = torch.load(run_dir / SUBPOLICY_FILE, map_location="cpu", weights_only=True)
        q = data["q"].double()
        for name, qi in zip(data["names"], q, strict=True):
            tables.append((f"sub-policy '{name}'", qi.numpy(), sub_ret.get(name, {}).get("full_reward")))
        tables.append(("naive Q-average (q_sum)", q.sum(0).numpy(), modes.get("q_sum", {}).get("final_return")))
    else:
        missing.append(f"no {SUBPOLICY_FILE}")
    if (run_dir / COMPOSITE_FILE).is_file():
        comp = load_composite(run_dir)
        for mode in ("value", "value_corrected"):
            if mode in comp:
                tables.append((f"blended ({mode})", comp[mode].double().numpy(),
                               modes.get(mode, {}).get("final_return")))
                break
        else:
            missing.append("no value / value_corrected composite")
    else:
        missing.append(f"no {COMPOSITE_FILE}")
    return tables, missing


def plot_policy_map(run: dict, path, passenger: str = "R", destination: str = "B") -> tuple[Path | None, list]:
    """Greedy action per taxi cell for one passenger location (``R``/``G``/``Y``/``B``/``taxi``) and destination.

    One panel per sub-policy, the Q-sum and the blended policy; red arrows drive into a wall, orange letters are
    illegal pick-ups/drop-offs. Returns ``(path or None if there is nothing to draw, problems)``.
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from blend_rl.envs.taxi import encode_state

    pas = IN_TAXI if passenger == "taxi" else LOCATIONS[passenger]
    dest = LOCATIONS[destination]
    tables, missing = _policy_tables(run)
    if not tables:
        return None, missing
    blocked = _map_walls()
    illegal = _illegal_table()
    from gymnasium.envs.toy_text.taxi import MAP

    n = len(tables)
    fig = Figure(figsize=(3.1 * n + 0.4, 4.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n))
    arrow = {0: (0, 1), 1: (0, -1), 2: (1, 0), 3: (-1, 0)}  # (dx, dy) in data coords, y grows downwards
    loc_colors = ("#e41a1c", "#4daf4a", "#d4b000", "#377eb8")
    for ax, (label, q, ret) in zip(axes, tables, strict=True):
        ax.set_xlim(-0.05, 5.05)
        ax.set_ylim(5.05, -0.05)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        for i, ((r, c), name) in enumerate(zip(LOCATION_CELLS, LOCATIONS, strict=True)):
            ax.add_patch(Rectangle((c, r), 1, 1, color=loc_colors[i], alpha=0.18, lw=0))
            ax.text(c + 0.06, r + 0.08, name, fontsize=8, color=loc_colors[i], va="top", ha="left",
                    fontweight="bold")
        if pas != IN_TAXI:
            r, c = LOCATION_CELLS[pas]
            ax.add_patch(Rectangle((c + 0.04, r + 0.04), 0.92, 0.92, fill=False, ec="magenta", lw=2, ls="--"))
        r, c = LOCATION_CELLS[dest]
        ax.add_patch(Rectangle((c + 0.08, r + 0.08), 0.84, 0.84, fill=False, ec="green", lw=2))
        for k in range(1, 5):
            ax.plot([k, k], [0, 5], color="0.85", lw=0.6)
            ax.plot([0, 5], [k, k], color="0.85", lw=0.6)
        ax.add_patch(Rectangle((0, 0), 5, 5, fill=False, ec="k", lw=3))
        for r in range(5):
            for c in range(4):
                if MAP[r + 1][2 * c + 2] == "|":
                    ax.plot([c + 1, c + 1], [r, r + 1], color="k", lw=3, solid_capstyle="butt")
        n_wall = n_illegal = 0
        for r in range(5):
            for c in range(5):
                s = encode_state(r, c, pas, dest)
                a = int(np.argmax(q[s]))
                if a in arrow:
                    bad = (r, c, a) in blocked
                    n_wall += bad
                    dx, dy = arrow[a]
                    color = "red" if bad else "k"
                    ax.annotate("", xy=(c + 0.5 + 0.3 * dx, r + 0.5 + 0.3 * dy),
                                xytext=(c + 0.5 - 0.3 * dx, r + 0.5 - 0.3 * dy),
                                arrowprops={"arrowstyle": "-|>", "color": color, "lw": 2.2 if bad else 1.5})
                else:
                    bad = bool(illegal[s, a])
                    n_illegal += bad
                    ax.text(c + 0.5, r + 0.5, "P" if a == 4 else "D", ha="center", va="center", fontsize=13,
                            fontweight="bold", color="darkorange" if bad else "k")
        title = label if ret is None else f"{label}\nreturn {ret:.1f}"
        ax.set_title(f"{title}\n{n_wall} into a wall, {n_illegal} illegal P/D", fontsize=9)
    where = "in the taxi" if pas == IN_TAXI else f"at {passenger}"
    fig.suptitle(f"{run['algo']} on {run['env']}, seed {run['seed']}: greedy action per taxi cell", fontsize=11)
    fig.supxlabel(f"passenger {where} (dashed magenta), destination {destination} (green); P/D = pick-up/drop-off; "
                  f"red = drives into a wall, orange = illegal pick-up/drop-off", fontsize=9)
    path = Path(path)
    with atomic_write(path) as tmp:  # whole or absent (a full disk leaves no cut PNG)
        fig.savefig(tmp, dpi=110)
    return path, missing


# --------------------------------------------------------------------------------------------------------------
# markdown
# --------------------------------------------------------------------------------------------------------------


def _num(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    v = float(v)
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    if abs(v) >= 100:
        return f"{v:.1f}"
    return f"{v:.3f}" if v != int(v) else f"{int(v)}"


def _ci(ci) -> str:
    lo, hi = ci
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return ""
    return f" [{_num(lo)}, {_num(hi)}]"


def _stat(s: dict, which: str) -> str:
    bound = "≥" if s[f"{which}_bound"] else ""
    return f"{bound}{_num(s[which])}{_ci(s[f'{which}_ci'])}"


def _per_seed(values) -> str:
    return ", ".join("never" if v is None else _num(v) for v in values)


RATIO_TEXT = ("Ratio of means, mean(mode) / mean(none) over the seeds both ran, with a paired 95 % bootstrap CI "
              "over seeds; < 1 means fewer steps than learning from scratch. Never-reached seeds are censored at "
              "the budget: `≥` marks a lower bound (the mode was censored), `≤` an upper bound (`none` was "
              "censored), `?` both (the true ratio can be either side); `–` when neither ever reached it. The "
              "per-seed counts compare each seed's own pair and need no censoring assumption.")


TO_NONE_TEXT = ("Threshold-free comparison: for each seed, the first evaluation point where the mode's curve reaches "
                "the final evaluation return of the same seed's `none` run (learning from scratch), censored at the "
                "budget when never reached (`never` per seed, `≥` on the statistics). `none` itself is the "
                "reference: the first point where it reaches its own final return. Ratio of means, mean(mode) / "
                "mean(none) over the seeds that ran both, with a paired 95 % bootstrap CI over seeds; < 1 means "
                "the mode gets there in fewer {unit}. `≥` marks a lower bound (the mode was censored), `≤` an upper "
                "bound (`none` was censored), `?` both.")


def _mode_label(mode: str) -> str:
    return f"`{mode}`" + (" (zero-shot)" if mode in ZERO_SHOT else "")


def _subpolicy_line(g: dict) -> str:
    cost = g["subpolicy_cost"]
    unit = g["x_unit"]
    if not cost["known"]:
        why = f" ({cost['reason']})" if cost["reason"] else ""
        return f"- sub-policies' own training {unit}: **unknown**{why}; not counted in the x axis or the ratios"
    sub_unit = cost["x_unit"] or unit
    parts = ", ".join(f"`{f['name']}` {f['budget']:,} (`{f['path']}`)" for f in cost["folders"])
    shared = (f"; shared: each folder serves up to {cost['users']} run folders of this group, so the seeds do not "
              f"vary the sub-policies" if cost.get("users", 0) > 1 else "")
    return (f"- sub-policies' own training (the sub-policy run folders the runs name): **{cost['total']:,} "
            f"{sub_unit}** in all ({parts}){shared}; **not counted** in the x axis or the ratios, reported "
            f"separately")


def _drum_markdown(g: dict) -> list[str]:
    """Drumming groups: frames to reach validation F1 levels per mode, and the paired ratio to ``none``."""
    if not g.get("drum"):
        return []
    unit = g["x_unit"]
    lines = [f"### {unit.capitalize()} to reach validation onset F1 (drumming, paired per seed)", "",
             (f"First evaluation at which the mean onset F1 on the fixed validation scores reached the level "
              f"(`never`: not within the budget, censored at it). Sub-policy {unit} are not counted here."), "",
             "| level | mode | reached | mean [CI] | per seed | final F1 | ratio vs `none` [95 % CI] | "
             "CI excludes 1? | censored seeds (mode / none) | per seed: faster / slower / tie / neither reached | "
             "verdict |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, per_mode in g["drum"].items():
        level = key.removeprefix("frames_to_f1_")
        for mode, e in per_mode.items():
            s = e["summary"]
            head = (f"| F1 {level} | {_mode_label(mode)} | {s['n_reached']}/{s['n']} | {_stat(s, 'mean')} | "
                    f"{_per_seed(s['values'])} | {_num(e['final_f1'])} |")
            r = e.get("ratio")
            lines.append(f"{head} {_ratio_cells(r)}" if r else f"{head} 1 (reference) | | | | |")
    lines.append("")
    if g.get("f1_png"):
        lines += [f"![validation F1]({g['f1_png']})", "",
                  (f"*Validation onset F1 ({g['f1_png']}): mean over seeds of each mode's F1 on the fixed validation "
                   f"scores at every evaluation, 95 % bootstrap band; dashed lines: the levels above; dotted: "
                   f"zero-shot modes (one evaluation, drawn flat).*"), ""]
    return lines


def _to_none_markdown(g: dict) -> list[str]:
    unit = g["x_unit"]
    lines = [f"### {unit.capitalize()} to reach the unshaped run's final evaluation return (paired per seed)", ""]
    tn = g["to_none_final"]
    if not tn:
        return lines + ["No `none` run (or no curves.csv) in this group: nothing to compare against.", ""]
    lines += [TO_NONE_TEXT.format(unit=unit), "",
              ("| mode | reached | mean [CI] | IQM [CI] | per seed (seeds) | ratio vs `none` [95 % CI] | "
               "CI excludes 1? | censored seeds (mode / none) | per seed: faster / slower / tie / neither reached "
               "| verdict |"),
              "|---|---|---|---|---|---|---|---|---|---|"]
    for mode, e in tn.items():
        s = e["summary"]
        seeds = ", ".join(str(x) for x in e["seeds"])
        head = (f"| {_mode_label(mode)} | {s['n_reached']}/{s['n']} | {_stat(s, 'mean')} | {_stat(s, 'iqm')} | "
                f"{_per_seed(s['values'])} ({seeds}) |")
        r = e.get("ratio")
        if r is None:
            lines.append(f"{head} 1 (reference) | | | | |")
            continue
        lines.append(f"{head} {_ratio_cells(r)}")
    lines.append("")
    first = tn.get("none", {}).get("at_first_eval", 0)
    if first:
        lines += [f"Note: in {first} of {tn['none']['summary']['n']} seeds `none`'s first evaluation already has a "
                  f"return at least its final one (the return did not rise while it learned), so {unit} to reach "
                  f"it say little about learning speed there" + ("; the best blending mode of a drumming group is "
                                                                 "chosen by validation F1 instead." if g.get("drum")
                                                                 else "."), ""]
    return lines


def _group_markdown(g: dict, curve_png: str | None, map_png: str | None, map_note: str | None) -> list[str]:
    unit = g["x_unit"]
    opt = g["optimal_return"]
    budget = "/".join(f"{b:,}" for b in g["budgets"])
    sub_reward = f" (sub-reward `{g['subreward']}`)" if g.get("subreward") else ""
    lines = [f"## `{g['algo']}` on `{g['env']}`{sub_reward}", ""]
    seeds = ", ".join(str(s) for s in sorted(set(g["seeds"])))
    if g["n_rows"] != g["n_seeds"]:  # a seed met in several folders for the same mode: each counts as one sample
        where = f" in {g['n_rows']} runs"
    elif g["n_runs"] != g["n_rows"]:  # single-mode jobs of a sweep: one folder per (seed, mode)
        where = f" ({g['n_runs']} run folders, paired by seed)"
    else:
        where = ""
    lines.append(f"- seeds: **{g['n_seeds']}** ({seeds}){where}")
    if opt is not None:
        lines.append(f"- optimal return: **{opt:.3f}**; 99 % threshold {threshold(opt, 0.99):.3f}, 95 % threshold "
                     f"{threshold(opt, 0.95):.3f}")
    else:
        lines.append(f"- optimal return: **unknown** (`optimal_return` is null): the optimum-based thresholds "
                     f"(steps to 99 % / 95 %), their columns and their ratios are skipped; modes are compared by "
                     f"{unit} to reach the unshaped (`none`) run's final evaluation return instead")
    lines.append(f"- budget: {budget} {unit} per composite learner (x axis: {unit})")
    sub = g["subpolicies"]
    if sub:
        lines.append(f"- sub-policies ({', '.join(sub.get('names', []))}): {sub.get('source')}, "
                     f"{sub.get('algo')}, {sub.get('steps'):,} {unit} each (not counted in the x axis)")
    if g.get("subpolicy_cost") is not None:
        lines.append(_subpolicy_line(g))
    st = g["stats"]
    if g["best_blend"]:
        b = g["best_blend"]
        cands = ", ".join(f"`{m}`" for m in BLEND_MODES if m in st)
        if g["best_by"] == "steps_to_99pct":
            s99 = st[b]["steps_to_99pct"]
            text = (f"- **best blending mode: `{b}`** (lowest mean steps to 99 % among "
                    f"{cands}: {_stat(s99, 'mean')} {unit}, "
                    f"reached in {s99['n_reached']}/{s99['n']} seeds)")
            r = g["ratios"].get("steps_to_99pct", {}).get(b)
            if r:
                text += f"; vs `none`: ratio {_ratio_text(r)}, {r['verdict']}"
        elif g["best_by"] == "to_none_final":
            e = g["to_none_final"][b]
            s = e["summary"]
            text = (f"- **best blending mode: `{b}`** (lowest mean {unit} to reach `none`'s final return among "
                    f"{cands}: {_stat(s, 'mean')} {unit}, reached in {s['n_reached']}/{s['n']} seeds)")
            r = e.get("ratio")
            if r:
                text += f"; vs `none`: ratio {_ratio_text(r)}, {r['verdict']}"
        elif g["best_by"].startswith("frames_to_f1_"):
            e = g["drum"][g["best_by"]][b]
            s = e["summary"]
            level = g["best_by"].removeprefix("frames_to_f1_")
            text = (f"- **best blending mode: `{b}`** (lowest mean {unit} to validation F1 {level}, the highest "
                    f"F1 level of the report that a blending mode reached, among {cands}: {_stat(s, 'mean')} {unit}, "
                    f"reached in {s['n_reached']}/{s['n']} seeds; final F1 {_num(e['final_f1'])})")
            r = e.get("ratio")
            if r:
                text += f"; vs `none`: ratio {_ratio_text(r)}, {r['verdict']}"
        elif g["best_by"] == "final_f1":
            levels = ", ".join(k.removeprefix("frames_to_f1_") for k in g["drum"])
            final = next(iter(g["drum"].values()))
            text = (f"- **best blending mode: `{b}`** by mean final validation F1 ({_num(final[b]['final_f1'])}"
                    f"; `none`: {_num(final['none']['final_f1']) if 'none' in final else 'not run'}); no blending "
                    f"mode reached any F1 level of the report ({levels}) in any seed")
        else:
            what = "reached 99 % within the budget" if opt is not None else "reached `none`'s final return"
            text = (f"- **best blending mode: `{b}`** by mean AUC ({_num(st[b]['auc']['mean'])}); no blending mode "
                    f"{what} in any seed")
        lines.append(text)
    else:
        lines.append(f"- no blending mode ({', '.join(BLEND_MODES)}) in these runs")
    for note in g["notes"]:
        lines.append(f"- note: {note}")
    lines.append("")

    if opt is not None:
        lines += [f"### Per-mode results ({unit})", "",
                  ("| mode | 99 % reached | 99 % mean [CI] | 99 % IQM [CI] | 95 % reached | 95 % mean [CI] | "
                   "95 % IQM [CI] | AUC mean [CI] | AUC IQM [CI] | final return mean [CI] | final IQM |"),
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for mode in g["modes"]:
            e = st[mode]
            s99, s95 = e["steps_to_99pct"], e["steps_to_95pct"]
            lines.append(f"| {_mode_label(mode)} | {s99['n_reached']}/{s99['n']} | {_stat(s99, 'mean')} | "
                         f"{_stat(s99, 'iqm')} | {s95['n_reached']}/{s95['n']} | {_stat(s95, 'mean')} | "
                         f"{_stat(s95, 'iqm')} | {_stat(e['auc'], 'mean')} | {_stat(e['auc'], 'iqm')} | "
                         f"{_stat(e['final_return'], 'mean')} | {_num(e['final_return']['iqm'])} |")
        order = ", ".join(str(w["seed"]) for w in g["rows"])
        lines += ["", (f"Per-seed steps to threshold (run order: seeds {order}; `never` = not reached within the "
                       f"budget):"),
                  "", "| mode | to 99 % | to 95 % |", "|---|---|---|"]
        for mode in g["modes"]:
            e = st[mode]
            lines.append(f"| `{mode}` | {_per_seed(e['steps_to_99pct']['values'])} | "
                         f"{_per_seed(e['steps_to_95pct']['values'])} |")
    else:
        lines += [f"### Per-mode results ({unit})", "",
                  "Optimum unknown: no steps-to-threshold columns.", "",
                  "| mode | seeds | AUC mean [CI] | AUC IQM [CI] | final return mean [CI] | final IQM |",
                  "|---|---|---|---|---|---|"]
        for mode in g["modes"]:
            e = st[mode]
            lines.append(f"| {_mode_label(mode)} | {e['n']} | {_stat(e['auc'], 'mean')} | {_stat(e['auc'], 'iqm')} "
                         f"| {_stat(e['final_return'], 'mean')} | {_num(e['final_return']['iqm'])} |")
    gaps = {m: st[m]["potential_gap"] for m in g["modes"] if "potential_gap" in st[m]}
    if gaps:
        lines += ["", "Potential gap (mean over seeds of E_start |Φ − V*|): "
                  + ", ".join(f"`{m}` {v:.3f}" for m, v in gaps.items())]
    lines.append("")

    if opt is not None:
        lines += ["### Ratio of steps-to-threshold to `none` (paired per seed)", ""]
        if not any(g["ratios"].values()):
            lines += ["No run of this group has both `none` and another mode: no paired ratios.", ""]
        else:
            lines += [RATIO_TEXT, "",
                      ("| mode | threshold | ratio [95 % CI] | CI excludes 1? | censored seeds (mode / none) | "
                       "per seed: faster / slower / tie / neither reached | verdict |"),
                      "|---|---|---|---|---|---|---|"]
            for key, _, label in THRESHOLDS:
                for mode, r in g["ratios"].get(key, {}).items():
                    lines.append(f"| {_mode_label(mode)} | {label} | {_ratio_cells(r)}")
            lines.append("")

    lines += _to_none_markdown(g)
    lines += _drum_markdown(g)

    lines += ["### Figures", ""]
    if curve_png and opt is not None:
        lines += [f"![learning curves]({curve_png})", "",
                  (f"*Learning curves ({curve_png}): mean exact return of each mode's greedy policy over "
                  f"{g['n_rows']} run(s), shaded 95 % bootstrap CI across seeds; dashed black: optimal return, "
                  f"dashed grey: 99 % threshold; dotted: zero-shot modes; coloured dashes: a mode whose mean curve "
                  f"equals an earlier one's (named in the legend). Left: full range on a symlog y axis "
                  f"(linear within ±10), since early returns near −20 000 would squash everything else. Right: y "
                  f"clipped to [optimal − {ZOOM_BELOW:.0f}, optimal + {ZOOM_ABOVE:.0f}], curves below it leave "
                  f"the panel.*"), ""]
    elif curve_png:
        lines += [f"![learning curves]({curve_png})", "",
                  (f"*Learning curves ({curve_png}): mean evaluation return of each mode (deterministic policy) "
                   f"vs {unit}, over the seeds holding that mode (counts in the legend), shaded 95 % bootstrap CI "
                   f"across seeds; linear y range from the data; no optimal line (the optimum is unknown).*"), ""]
    else:
        lines += ["No curves.csv in these runs: no learning-curve plot.", ""]
    if map_note is None:  # no policy map for this kind of group (neural runs)
        return lines
    if map_png:
        lines += [f"![policy map]({map_png})", "", f"*Policy map ({map_png}): {map_note}*", ""]
    else:
        lines += [f"No policy map: {map_note}", ""]
    return lines


def _ratio_cells(r: dict) -> str:
    """The table cells of one paired ratio: ratio, CI excludes 1?, censoring, per-seed counts, verdict."""
    none_info = r["censored_num"] == r["n"] and r["censored_den"] == r["n"]
    ex = "n/a" if r["excludes_one"] is None or none_info else ("yes" if r["excludes_one"] else "no")
    ps = r["per_seed"]
    return (f"{'–' if none_info else _ratio_text(r)} | {ex} | {r['censored_num']} / {r['censored_den']} of "
            f"{r['n']} | {ps['faster']} / {ps['slower']} / {ps['tie']} / {ps['unknown']} | {r['verdict']} |")


def _ratio_text(r: dict) -> str:
    mark = {"exact": "", "lower": "≥", "upper": "≤", "unknown": "?"}[r["kind"]]
    return f"{mark}{_num(r['ratio'])}{_ci(r['ci'])}"


def _header(root, runs: list, groups: list, skipped: list) -> list[str]:
    neural = [g for g in groups if g["optimal_return"] is None]
    lines = ["# Taxi blending report" if not neural else "# Blending report", "",
             f"Source: `{root}`: {len(runs)} run(s) in {len(groups)} (algo, env) group(s).", "",
             ("How to read it: steps to 99 % / 95 % are the first evaluation point where the greedy policy's exact "
             "expected return reaches that fraction of the optimal return (`blend_rl.curves.threshold`). "
             "IQM = interquartile mean (`scipy.stats.trim_mean(x, 0.25)`; with fewer than 4 seeds it trims nothing "
             "and equals the mean). [CI] = 95 % percentile bootstrap over seeds (`scipy.stats.bootstrap`, "
             f"{N_RESAMPLES:,} resamples); with few seeds these intervals are optimistic, with one seed none is "
             "given. **Censoring:** a threshold never reached within the budget counts as the budget and the "
             "statistic is then a lower bound, marked `≥` (its CI too is a CI of the bound); `reached` counts the "
             "seeds that actually reached it. The IQM loses its `≥` when all censored seeds fall in the trimmed "
             "top quarter. Zero-shot modes (q_sum, gpi) do not learn: their curves are flat and their steps are "
             "0 or never."), "",
             ("Every group also gets a threshold-free comparison: the x (steps, iterations or frames) at which a "
              "mode's curve first reaches the final evaluation return of the same seed's `none` run, censored at the "
              "budget, and its paired ratio to `none`'s own. Runs are paired across folders by seed: a Taxi folder "
              "holds every mode, a neural folder one mode (`shaping.modes[0]`).")]
    if neural:
        lines += ["", ("Neural groups (" + ", ".join(f"`{g['algo']}` on `{g['env']}`" for g in neural) + "): the "
                       "optimal return is unknown, so the steps-to-99 % / 95 % columns and ratios are skipped and "
                       "only the threshold-free comparison is given; x is env frames; no policy map. The "
                       "sub-policies' own training frames are not counted in the x axis or the ratios: they are "
                       "listed separately per group (or `unknown` when their run folders cannot be found).")]
    lines.append("")
    if skipped:
        lines += ["Problems while reading runs:", ""] + [f"- {s}" for s in skipped] + [""]
    return lines


def write_report(root, out=None, *, passenger: str = "R", destination: str = "B", f1_levels=F1_LEVELS) -> Path:
    """Write ``report.md`` and the PNGs for the runs below ``root`` into ``out`` (default ``root``).

    ``root`` may be a list of folders, read together (runs paired by seed across all of them; ``out`` defaults to
    the first).

    ``passenger`` (``R``/``G``/``Y``/``B``/``taxi``) and ``destination`` (``R``/``G``/``Y``/``B``) fix the state
    slice drawn in the policy maps; ``f1_levels`` are the validation F1 levels of the drumming table (frames to
    reach each). Returns the path of ``report.md``.

    Raises:
        NoRunsError: no readable ``metrics.json`` below ``root``.
        ValueError: an invalid passenger / destination.
    """
    if passenger not in (*LOCATIONS, "taxi"):
        raise BlendError(f"passenger must be one of {[*LOCATIONS, 'taxi']}, got {passenger!r}")
    if destination not in LOCATIONS:
        raise BlendError(f"destination must be one of {list(LOCATIONS)}, got {destination!r}")
    if passenger == destination:
        raise BlendError(f"passenger and destination are both {passenger}: Taxi never visits such states (the "
                         f"episode ends on delivery); pick a different destination")
    roots = [Path(r) for r in ([root] if isinstance(root, (str, Path)) else root)]
    for r in roots:
        if not r.is_dir():
            raise NoRunsError(f"{r} is not a folder")
    runs, skipped = [], []
    for r in roots:  # several folders: one study's sweeps (e.g. a later mode's learners beside the first sweep's)
        got, problems = _collect(r)
        runs += got
        skipped += problems
    runs.sort(key=lambda r: (r["algo"], r["env"], r["seed"], str(r["run_dir"])))
    root = roots[0]
    if not runs:
        extra = f" ({len(skipped)} unreadable: {'; '.join(skipped)})" if skipped else ""
        raise NoRunsError(f"no metrics.json found anywhere below {root}{extra}. Produce runs with e.g. "
                          f"`python train.py -m seed=0,1,2 hydra.sweep.dir={root}`.")
    out = Path(out) if out is not None else root
    out.mkdir(parents=True, exist_ok=True)
    groups = aggregate(runs, root, f1_levels)
    lines = _header(", ".join(f"{r}" for r in roots), runs, groups, skipped)
    for g in groups:
        stem = f"{_safe(g['algo'])}_{_safe(g['env'])}" + (f"_{_safe(g['subreward'])}" if g.get("subreward") else "")
        curve_png = None
        if g["curves"]:
            curve_png = plot_curves(g, out / f"curves_{stem}.png").name
        if g["f1_curves"]:
            g["f1_png"] = plot_f1_curves(g, out / f"f1_{stem}.png").name
        if not g["taxi"]:  # policy maps draw Taxi Q-tables: nothing to draw for neural runs
            lines += _group_markdown(g, curve_png, None, None)
            continue
        first = g["first_run"]
        where = "in the taxi" if passenger == "taxi" else f"waiting at {passenger}"
        try:
            map_path, missing = plot_policy_map(first, out / f"policy_map_{stem}.png", passenger, destination)
        except (OSError, RuntimeError, ValueError, KeyError, pickle.UnpicklingError) as exc:  # unreadable tables
            map_path, missing = None, [f"could not read the Q-tables ({type(exc).__name__}: {exc})"]
        if map_path is not None:
            map_note = (f"greedy action in each taxi cell of seed {first['seed']} (`{first['run_dir']}`), passenger "
                        f"{where}, destination {destination}; arrows are moves, P/D pick-up/drop-off; red arrows "
                        f"drive into a wall (no move, wall penalty), orange letters are illegal pick-ups/drop-offs. "
                        f"Panels: each sub-policy, the naive Q-sum (argmax of Σ Q_i, i.e. the average's argmax), "
                        f"the blended composite; titles give each policy's exact return on the full reward.")
            if missing:
                map_note += " Missing: " + "; ".join(missing) + "."
            map_png = map_path.name
        else:
            map_note, map_png = "; ".join(missing) + f" in `{first['run_dir']}`.", None
        lines += _group_markdown(g, curve_png, map_png, map_note)
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines).rstrip() + "\n")
    return path


# --------------------------------------------------------------------------------------------------------------
# compare: one mode's learners in two rounds, paired per seed
# --------------------------------------------------------------------------------------------------------------

COMPARE_F1_LEVELS = (0.5, 0.7, 0.8, *F1_LEVELS)


def _round_learners(root, mode: str, f1_levels) -> dict:
    """``{"seeds": {seed: (budget, {level: x or None}, per-evaluation values)}, "metric", "levels", "unit"}``: the
    ``mode`` learners of the first full-reward group under ``root`` that has the mode.

    Drumming runs: validation F1 per evaluation and frames to each F1 level; others: the return per evaluation
    (``curves.csv``) and, with a known optimum, steps to 99 % / 95 % of it. A seed met in several folders keeps the
    first (in folder order)."""
    root = Path(root)
    groups = [g for g in aggregate(collect_runs(root), root, f1_levels=f1_levels)
              if mode in g["modes"] and not g["subreward"]]
    if not groups:
        raise NoRunsError(f"{root} holds no finished {mode!r} learner (a run folder whose metrics.json has it); "
                          f"give the folder of a sweep or blend round")
    g = groups[0]
    drum = bool(g["drum"])
    levels = [(f"F1 {lv:g}", lv) for lv in f1_levels] if drum else \
        [(label, key) for key, _, label in THRESHOLDS] if g["optimal_return"] is not None else []
    seeds = {}
    for w in g["rows"]:
        if mode not in w["modes"] or w["seed"] in seeds:
            continue
        run = w["modes"][mode]
        if drum:
            scored = _f1_evals(run, mode, root)
            values = [f for _, f in scored]
            reach = {label: _frames_to_f1(run, mode, lv, scored) for label, lv in levels}
        else:
            values = list(run["curves"][mode][1]) if mode in run["curves"] else []
            reach = {label: run["modes"][mode].get(key) for label, key in levels}
        seeds[w["seed"]] = (run["budget"], reach, values)
    return {"seeds": seeds, "metric": "F1" if drum else "return", "levels": [label for label, _ in levels],
            "unit": g["x_unit"], "key": (g["algo"], g["env"])}


def _paired_difference(x: np.ndarray, y: np.ndarray) -> str:
    if len(x) < 2:
        return f"{(y - x).mean():+.3f} (no CI: < 2 seeds)"
    lo, hi = bootstrap_ci((y, x), lambda u, v, axis=-1: u.mean(axis) - v.mean(axis), paired=True)
    return f"{(y - x).mean():+.3f} [{lo:+.3f}, {hi:+.3f}]"


def compare_rounds(root_a, root_b, mode: str = "none", labels=("A", "B"), f1_levels=COMPARE_F1_LEVELS) -> str:
    """One mode's learners in two rounds (two sweep or blend folders), paired per seed; returns the text.

    Per round: the metric (validation F1 for drumming runs, else the evaluation return) at the first and last
    evaluation per seed and its mean over the later evaluations. Then the paired difference B - A of that mean (an
    area under the curve), of the final value and of the value at each evaluation, with paired percentile-bootstrap
    CIs over seeds (:func:`bootstrap_ci`); and per level (F1 levels, or 99 % / 95 % of a known optimum) both
    learners' x per seed and the paired ratio of means B / A with its CI and verdict (:func:`paired_ratio`: < 1
    means round B's learner gets there sooner). Seeds present in only one round are left out."""
    a, b = _round_learners(root_a, mode, f1_levels), _round_learners(root_b, mode, f1_levels)
    if a["metric"] != b["metric"] or a["key"] != b["key"]:
        raise NoRunsError(f"{root_a} ({a['key'][0]} on {a['key'][1]}) and {root_b} ({b['key'][0]} on "
                          f"{b['key'][1]}) are different experiments; compare two rounds of one")
    seeds = sorted(set(a["seeds"]) & set(b["seeds"]))
    if not seeds:
        raise NoRunsError(f"{root_a} (seeds {sorted(a['seeds'])}) and {root_b} (seeds {sorted(b['seeds'])}) share no "
                          f"seed of {mode!r}; run the same seeds in both")
    la, lb = labels
    metric, unit = a["metric"], a["unit"]
    n = min(len(r["seeds"][s][2]) for r in (a, b) for s in seeds)
    lines = [f"seeds {seeds}; {mode} learners; A = {la}: {root_a}; B = {lb}: {root_b}"]
    if n == 0:
        raise NoRunsError(f"the {mode!r} learners of {root_a} / {root_b} have no evaluations to compare")
    if any(len(r["seeds"][s][2]) != n for r in (a, b) for s in seeds):
        lines.append(f"  (evaluations differ in number: the first {n} of each are compared)")
    va = np.array([a["seeds"][s][2][:n] for s in seeds])
    vb = np.array([b["seeds"][s][2][:n] for s in seeds])
    for name, v in ((la, va), (lb, vb)):
        later = f"{v[:, 1:].mean():.3f}" if n > 1 else "n/a"
        lines.append(f"  {name}: {metric} at the first evaluation {v[:, 0].mean():.3f} "
                     f"({', '.join(f'{x:.2f}' for x in v[:, 0])}) | final {v[:, -1].mean():.3f} "
                     f"({', '.join(f'{x:.2f}' for x in v[:, -1])}) | mean over the later evaluations {later}")
    diffs = [("final " + metric, va[:, -1], vb[:, -1])]
    if n > 1:
        diffs.insert(0, (f"mean {metric} over the later evaluations", va[:, 1:].mean(1), vb[:, 1:].mean(1)))
    for name, x, y in diffs:
        lines.append(f"  {name}, B - A: {_paired_difference(x, y)} (paired, over seeds)")
    if n > 1:
        lines.append(f"  {metric} at each evaluation, B - A: " + "; ".join(
            f"{i}: {_paired_difference(va[:, i], vb[:, i])}" for i in range(1, n)) + " (evaluation index)")

    def shown(v):
        return ", ".join("never" if x is None else f"{x:,}" for x in v)

    for label in a["levels"]:
        if label not in b["levels"]:
            continue
        den, num = [a["seeds"][s][1][label] for s in seeds], [b["seeds"][s][1][label] for s in seeds]
        r = paired_ratio(num, den, [b["seeds"][s][0] for s in seeds], [a["seeds"][s][0] for s in seeds])
        lines.append(f"  {label} ({unit}): A {shown(den)} | B {shown(num)} | ratio B/A {r['ratio']:.2f} "
                     f"[{r['ci'][0]:.2f}, {r['ci'][1]:.2f}] ({r['kind']}), {r['verdict']}")
    return "\n".join(lines)


def compare_main(argv) -> int:
    """``python -m blend_rl.report compare ROOT_A ROOT_B [--mode none] [--labels A B] [--f1-levels ...]``."""
    parser = argparse.ArgumentParser(prog="python -m blend_rl.report compare",
                                     description=compare_rounds.__doc__.split("\n\n")[0])
    parser.add_argument("root_a", help="round A: a sweep or blend folder (searched recursively for metrics.json)")
    parser.add_argument("root_b", help="round B")
    parser.add_argument("--mode", default="none", help="the learners to compare (default: none)")
    parser.add_argument("--labels", nargs=2, default=("A", "B"), metavar=("A", "B"), help="names of the two rounds")
    parser.add_argument("--f1-levels", type=float, nargs="+", default=list(COMPARE_F1_LEVELS), metavar="F1",
                        help="drumming runs: validation F1 levels (default 0.5 0.7 0.8 0.9 0.95)")
    args = parser.parse_args(argv)
    bad = [f for f in args.f1_levels if not 0.0 < f <= 1.0]
    if bad:
        parser.error(f"--f1-levels {bad}: an onset F1 level lies in (0, 1]")
    try:
        print(compare_rounds(args.root_a, args.root_b, args.mode, tuple(args.labels), tuple(args.f1_levels)))
    except BlendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def main(argv=None) -> int:
    """Command line: ``python -m blend_rl.report ROOT [--out DIR] [--passenger P] [--destination D]
    [--f1-levels F1 ...]``, or ``python -m blend_rl.report compare ...`` (:func:`compare_main`).

    Prints the markdown to stdout. Returns (and exits with) 0 on success, 2 on an input error such as a folder
    without any ``metrics.json``.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["compare"]:
        return compare_main(argv[1:])
    parser = argparse.ArgumentParser(prog="python -m blend_rl.report", description=__doc__.split("\n\n")[0],
                                     epilog="python -m blend_rl.report compare ROOT_A ROOT_B [--mode M] "
                                            "[--labels A B]: one mode's learners in two rounds, paired per seed")
    parser.add_argument("root", nargs="+", help="multirun folder(s) (searched recursively for metrics.json; "
                        "several: read together, e.g. a later sweep of one mode beside the first)")
    parser.add_argument("--out", default=None, help="output folder for report.md and PNGs (default: ROOT)")
    parser.add_argument("--passenger", default="R", choices=[*LOCATIONS, "taxi"],
                        help="passenger location in the policy maps (default R; 'taxi' = already picked up)")
    parser.add_argument("--destination", default="B", choices=list(LOCATIONS),
                        help="destination in the policy maps (default B)")
    parser.add_argument("--f1-levels", type=float, nargs="+", default=list(F1_LEVELS), metavar="F1",
                        help="drumming runs: validation F1 levels to report frames-to-reach for (default 0.9 0.95)")
    args = parser.parse_args(argv)
    bad = [f for f in args.f1_levels if not 0.0 < f <= 1.0]
    if bad:
        parser.error(f"--f1-levels {bad}: an onset F1 level lies in (0, 1]")
    try:
        path = write_report(args.root, args.out, passenger=args.passenger, destination=args.destination,
                            f1_levels=tuple(args.f1_levels))
    except BlendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full or read-only --out: one line naming the file
        line = disk_error_line(exc)
        if line is None:
            raise
        print(f"error: {line}", file=sys.stderr)
        return 2
    print(path.read_text())
    print(f"report written to {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
