"""``python -m blend_rl.report compare A B``: one mode's learners in two rounds, paired per seed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from blend_rl.errors import BlendError
from blend_rl.report.aggregate import F1_LEVELS, THRESHOLDS, _f1_evals, _frames_to_f1, aggregate
from blend_rl.report.collect import NoRunsError, collect_runs
from blend_rl.report.stats import bootstrap_ci, paired_ratio

COMPARE_F1_LEVELS = (0.5, 0.7, 0.8, *F1_LEVELS)


def _round_learners(root, mode: str, f1_levels) -> dict:
    """``{"seeds": {seed: (budget, {level: x or None}, per-evaluation values)}, "metric", "levels", "unit"}``: the
    ``mode`` learners of the first full-reward group under ``root`` that has the mode.

    Drumming runs: validation F1 per evaluation and frames to each F1 level; others: the return per evaluation
    (``curves.csv``) and, with a known optimum, steps to 99 % / 95 % of it. A seed met in several folders keeps the
    first (in folder order)."""
    root = Path(root)
    groups = [
        g for g in aggregate(collect_runs(root), root, f1_levels=f1_levels) if mode in g["modes"] and not g["subreward"]
    ]
    if not groups:
        raise NoRunsError(
            f"{root} holds no finished {mode!r} learner (a run folder whose metrics.json has it); "
            f"give the folder of a sweep or blend round"
        )
    g = groups[0]
    drum = bool(g["drum"])
    levels = (
        [(f"F1 {lv:g}", lv) for lv in f1_levels]
        if drum
        else [(label, key) for key, _, label in THRESHOLDS]
        if g["optimal_return"] is not None
        else []
    )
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
            values = list(run.curves[mode][1]) if mode in run.curves else []
            reach = {label: run.modes[mode].get(key) for label, key in levels}
        seeds[w["seed"]] = (run.budget, reach, values)
    return {
        "seeds": seeds,
        "metric": "F1" if drum else "return",
        "levels": [label for label, _ in levels],
        "unit": g["x_unit"],
        "key": (g["algo"], g["env"]),
    }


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
        raise NoRunsError(
            f"{root_a} ({a['key'][0]} on {a['key'][1]}) and {root_b} ({b['key'][0]} on "
            f"{b['key'][1]}) are different experiments; compare two rounds of one"
        )
    seeds = sorted(set(a["seeds"]) & set(b["seeds"]))
    if not seeds:
        raise NoRunsError(
            f"{root_a} (seeds {sorted(a['seeds'])}) and {root_b} (seeds {sorted(b['seeds'])}) share no "
            f"seed of {mode!r}; run the same seeds in both"
        )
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
        lines.append(
            f"  {name}: {metric} at the first evaluation {v[:, 0].mean():.3f} "
            f"({', '.join(f'{x:.2f}' for x in v[:, 0])}) | final {v[:, -1].mean():.3f} "
            f"({', '.join(f'{x:.2f}' for x in v[:, -1])}) | mean over the later evaluations {later}"
        )
    diffs = [("final " + metric, va[:, -1], vb[:, -1])]
    if n > 1:
        diffs.insert(0, (f"mean {metric} over the later evaluations", va[:, 1:].mean(1), vb[:, 1:].mean(1)))
    for name, x, y in diffs:
        lines.append(f"  {name}, B - A: {_paired_difference(x, y)} (paired, over seeds)")
    if n > 1:
        lines.append(
            f"  {metric} at each evaluation, B - A: "
            + "; ".join(f"{i}: {_paired_difference(va[:, i], vb[:, i])}" for i in range(1, n))
            + " (evaluation index)"
        )

    def shown(v):
        return ", ".join("never" if x is None else f"{x:,}" for x in v)

    for label in a["levels"]:
        if label not in b["levels"]:
            continue
        den, num = [a["seeds"][s][1][label] for s in seeds], [b["seeds"][s][1][label] for s in seeds]
        r = paired_ratio(num, den, [b["seeds"][s][0] for s in seeds], [a["seeds"][s][0] for s in seeds])
        lines.append(
            f"  {label} ({unit}): A {shown(den)} | B {shown(num)} | ratio B/A {r['ratio']:.2f} "
            f"[{r['ci'][0]:.2f}, {r['ci'][1]:.2f}] ({r['kind']}), {r['verdict']}"
        )
    return "\n".join(lines)


def compare_main(argv) -> int:
    """``python -m blend_rl.report compare ROOT_A ROOT_B [--mode none] [--labels A B] [--f1-levels ...]``."""
    parser = argparse.ArgumentParser(
        prog="python -m blend_rl.report compare", description=compare_rounds.__doc__.split("\n\n")[0]
    )
    parser.add_argument("root_a", help="round A: a sweep or blend folder (searched recursively for metrics.json)")
    parser.add_argument("root_b", help="round B")
    parser.add_argument("--mode", default="none", help="the learners to compare (default: none)")
    parser.add_argument("--labels", nargs=2, default=("A", "B"), metavar=("A", "B"), help="names of the two rounds")
    parser.add_argument(
        "--f1-levels",
        type=float,
        nargs="+",
        default=list(COMPARE_F1_LEVELS),
        metavar="F1",
        help="drumming runs: validation F1 levels (default 0.5 0.7 0.8 0.9 0.95)",
    )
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
