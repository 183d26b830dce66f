"""Grouping runs by ``(algo, env)``, pairing folders by seed and every per-mode statistic of the report.

Includes the drumming figures (frames to validation-F1 levels, F1 curves) and the sub-policies' training cost.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from blend_rl.curves import steps_to
from blend_rl.report.collect import Run, _resolve_run_folder, _shown
from blend_rl.report.modes import MODE_ORDER, base_mode, is_blend, is_zero_shot
from blend_rl.report.stats import _mean_stat, bootstrap_ci, paired_ratio, summarize_values

F1_LEVELS = (0.9, 0.95)  # drumming runs: validation F1 milestones reported by default
THRESHOLDS = (("steps_to_99pct", 0.99, "99 %"), ("steps_to_95pct", 0.95, "95 %"))
# Config keys that may differ between the seeds of one group without making them different experiments.
_IGNORED_CONFIG_KEYS = ("seed", "progress", "threads", "device", "logger.")


def _seed_rows(runs: list[Run]) -> list[dict]:
    """Pair runs across folders by seed: ``[{"seed": s, "modes": {mode: run}}]``, sorted by seed.

    A mode's value for seed ``s`` comes from whichever folder holds that mode for ``s`` (a Taxi folder holds all
    modes, a neural one a single mode). A (seed, mode) met again in a later folder opens a further row of that
    seed, so that every folder still counts as one sample.
    """
    rows: list[dict] = []
    for r in runs:
        for mode in r.modes:
            row = next((w for w in rows if w["seed"] == r.seed and mode not in w["modes"]), None)
            if row is None:
                row = {"seed": r.seed, "modes": {}}
                rows.append(row)
            row["modes"][mode] = r
    rows.sort(key=lambda w: w["seed"])  # stable: rows of one seed keep their folder order
    return rows


def _to_none_final(row: dict, mode: str):
    """``(x, budget)``: first x where ``mode``'s curve reaches the final return of the same seed's ``none`` run.

    ``x`` is None when never reached (censored at ``budget``); returns None when either curve is missing.
    """
    run, base = row["modes"].get(mode), row["modes"].get("none")
    if run is None or base is None or mode not in run.curves or "none" not in base.curves:
        return None
    x, y = run.curves[mode]
    target = float(base.curves["none"][1][-1])
    return steps_to(x, y, target), run.budget


def _final_f1(run: Run, mode: str, scored: list[tuple[int, float]]) -> float:
    """The run's final validation F1: its ``metrics.json`` summary, else its last scored evaluation (nan: none)."""
    value = run.modes[mode].get("final_f1")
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


def _ordered_modes(modes) -> list[str]:
    """The registry's order; a variant label (``value[0,1]``) right after its mode, unknown names last."""

    def rank(m):
        return MODE_ORDER.index(base_mode(m)) if base_mode(m) in MODE_ORDER else len(MODE_ORDER)

    return sorted(set(modes), key=lambda m: (rank(m), m != base_mode(m), m))


def _curve_stack(runs, mode):
    """``(x, Y)`` with one row of ``Y`` per run having the mode; interpolated onto a common grid if needed."""
    pairs = [r.curves[mode] for r in runs if mode in r.curves]
    if not pairs:
        return None, None, False
    x0 = pairs[0][0]
    if all(len(x) == len(x0) and np.array_equal(x, x0) for x, _ in pairs):
        return x0, np.stack([y for _, y in pairs]), False
    x_max = min(x[-1] for x, _ in pairs)
    grid = np.unique(np.concatenate([x[x <= x_max] for x, _ in pairs]))
    return grid, np.stack([np.interp(grid, x, y) for x, y in pairs]), True


_SUBPOLICY_KEYS = ("shaping.modes", "shaping.subpolicies", "shaping.subpolicies_from", "shaping.zero_reward")


def _neural_subpolicies(runs: list[Run], root: Path | None = None) -> dict:
    """Sub-policies' own training cost from the runs' ``.hydra/config.yaml`` (``shaping.subpolicies``).

    Returns ``{"known": bool, "reason", "folders": [{"path", "name", "budget", "x_unit"}], "total", "x_unit"}``:
    ``total`` sums the ``budget`` of every distinct sub-policy run folder named by any run of the group.
    """
    lists, reasons = [], []
    for r in runs:
        if set(r.modes) <= {"none"}:  # learning from scratch uses no sub-policy
            continue
        nested = (r.subpolicies or {}).get("runs")
        if nested:  # a blend experiment's metrics.json names the sub-policy runs of all its modes
            lists.append((r, list(nested.values())))
            continue
        cfg = r.config
        if cfg is None:
            reasons.append(f"no readable .hydra/config.yaml in `{r.run_dir}`")
            continue
        sub = cfg.get("shaping.subpolicies")
        if isinstance(sub, str):
            sub = [sub]
        if not sub:
            reasons.append(f"`shaping.subpolicies` is empty in `{r.run_dir}`")
            continue
        lists.append((r, list(sub)))
    if not lists:
        return {
            "known": False,
            "reason": "; ".join(reasons) or "no run of this group uses sub-policies",
            "folders": [],
            "total": None,
            "x_unit": None,
        }
    folders, seen = [], {}
    for r, sub in lists:
        for p in sub:
            found = _resolve_run_folder(p, r, root)
            if found is None:
                reasons.append(f"sub-policy folder `{p}` (from `{r.run_dir}`) has no reachable metrics.json")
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
            folders.append(
                {
                    "path": _shown(found),
                    "name": m.get("subreward") or found.name,
                    "budget": budget,
                    "x_unit": m.get("x_unit", "frames"),
                }
            )
    known = not reasons and bool(folders)
    units = sorted({f["x_unit"] for f in folders})
    return {
        "known": known,
        "reason": "; ".join(reasons),
        "folders": folders,
        "users": max(seen.values(), default=0),
        "total": sum(f["budget"] for f in folders) if known else None,
        "x_unit": units[0] if len(units) == 1 else "/".join(units) or None,
    }


_NO_F1 = object()  # a run without validation F1 figures (not a drumming run)


def _f1_evals(run: Run, mode: str, root: Path | None = None) -> list[tuple[int, float]]:
    """``[(frames, validation F1)]`` of ``mode`` in ``run``, from its stored evaluations (empty: none stored).

    A one-mode neural run stores its own; a blend experiment's folder names its nested run per mode
    (``metrics.json`` ``runs``), whose evaluations are read.
    """
    evals = _mode_metrics(run, mode, root).get("evals")
    return [(int(e["frames"]), float(e["f1"])) for e in evals or [] if e.get("f1") is not None]


def _mode_metrics(run: Run, mode: str, root: Path | None = None) -> dict:
    """The ``metrics.json`` of ``mode``'s learner in ``run``: the run's own (one-mode neural run), or its nested
    run's (a blend experiment's folder names one per mode, ``metrics.json`` ``runs``); ``{}`` if unreadable."""
    metrics = run.metrics
    if len(run.modes) == 1 and "evals" in metrics:
        return metrics
    name = base_mode(mode)  # nested runs are named by the registry mode, not the report's label
    nested = (metrics.get("runs") or {}).get(name)
    if nested is None:
        return {}
    folder = _resolve_run_folder(nested, run, root) or _resolve_run_folder(Path("modes") / name, run, None)
    try:
        return json.loads((folder / "metrics.json").read_text()) if folder is not None else {}
    except (OSError, ValueError):
        return {}


def _gpi_critic_frames(runs: list[Run], root: Path | None = None) -> dict:
    """``{mode: sorted frame counts}``: the task-env frames on which ``gpi`` / ``gpi_init`` fitted their successor
    critics (``shaping.gpi_frames``, collected by the sub-policies), per mode over the group's runs."""
    out: dict[str, set[int]] = {}
    for r in runs:
        for mode in r.modes:
            m = _mode_metrics(r, mode, root) if base_mode(mode) in ("gpi", "gpi_init") else {}
            cost = (m.get("zero_shot") or {}).get("gpi") or m.get("gpi_init")
            if cost and cost.get("frames") is not None:
                out.setdefault(mode, set()).add(int(cost["frames"]))
    order = {m: i for i, m in enumerate(MODE_ORDER)}
    return {m: sorted(out[m]) for m in sorted(out, key=lambda m: (order.get(base_mode(m), len(order)), m))}


def _frames_to_f1(run: Run, mode: str, level: float, scored: list[tuple[int, float]]):
    """Frames at which ``mode``'s validation F1 in ``run`` first reached ``level`` (None: never).

    Read off the stored evaluations ``scored`` (:func:`_f1_evals`); falls back to the ``frames_to_f1_<level>``
    summary when there are none, and returns :data:`_NO_F1` when neither holds F1 figures (not a drumming run).
    """
    if scored:
        return next((x for x, f1 in scored if f1 >= level), None)
    key = f"frames_to_f1_{level:g}"
    entry = run.modes[mode]
    return entry[key] if key in entry else _NO_F1


def _f1_curves(evals: dict, modes: list[str]) -> dict:
    """``{mode: {"x", "runs", "mean", "lo", "hi"}}``: validation F1 per evaluation over seeds (drumming runs).

    ``evals``: ``{(seed row, mode): [(frames, F1)]}`` in row order (:func:`_f1_evals`). A zero-shot mode (one
    evaluation) is drawn flat over the others' x range; seeds whose evaluation points differ from the first seed's
    are left out rather than interpolated (F1 is not a smooth curve)."""
    per_mode = {m: [c for (_, mode), c in evals.items() if mode == m] for m in modes}
    per_mode = {m: [c for c in cs if c] for m, cs in per_mode.items()}
    learned = [cs[0] for m, cs in per_mode.items() if cs and not is_zero_shot(m) and len(cs[0]) > 1]
    if not learned:
        return {}
    grid = np.array([x for x, _ in learned[0]], dtype=float)
    out = {}
    for mode, cs in per_mode.items():
        if is_zero_shot(mode):
            ys = [np.full(len(grid), c[0][1]) for c in cs]
        else:
            ys = [np.array([f for _, f in c]) for c in cs if [x for x, _ in c] == list(grid)]
        if not ys:
            continue
        Y = np.stack(ys)
        lo, hi = bootstrap_ci(Y, _mean_stat, axis=0)
        out[mode] = {"x": grid, "runs": Y, "mean": Y.mean(0), "lo": np.asarray(lo), "hi": np.asarray(hi)}
    return out


def _group(runs: list[Run], root: Path | None = None, f1_levels=F1_LEVELS) -> dict:
    first = runs[0]
    notes = []
    seeds = [r.seed for r in runs]
    rows = _seed_rows(runs)
    row_seeds = [w["seed"] for w in rows]
    if len(set(row_seeds)) < len(row_seeds):
        dup = sorted({s for s in row_seeds if row_seeds.count(s) > 1})
        notes.append(f"seed(s) {dup} appear in more than one run folder; every folder counts as one sample.")
    budgets = sorted({r.budget for r in runs})
    if len(budgets) > 1:
        notes.append(
            f"runs have different budgets {budgets}; never-reached values are censored at each run's own budget."
        )
    known = [r.optimal_return for r in runs if r.optimal_return is not None]
    optimum = first.optimal_return
    if known and len(known) < len(runs):
        notes.append("some runs of this group give an optimal return and some do not: it is treated as unknown.")
        optimum = None
    else:
        optima = sorted({round(v, 9) for v in known})
        if len(optima) > 1:
            notes.append(f"runs disagree on the optimal return {optima}; the first run's is used.")
    configs = [r for r in runs if r.config is not None]
    if len(configs) > 1:
        keys = sorted(set().union(*(r.config for r in configs)))

        def _differs(k, rs):
            return len({json.dumps(r.config.get(k), sort_keys=True, default=str) for r in rs}) > 1

        differ = [
            k for k in keys if not k.startswith((*_IGNORED_CONFIG_KEYS, "hydra", "shaping.")) and _differs(k, configs)
        ]
        # shaping.* may differ between the folders of different modes (one mode per neural folder): compare it
        # only between folders holding the same modes.
        by_modes: dict[tuple, list] = {}
        for r in configs:
            by_modes.setdefault(tuple(sorted(r.modes)), []).append(r)
        # The sub-policy folders differ by nature (one set per seed, or one shared set): the sub-policy line says
        # which, so they are no config difference.
        differ += sorted(
            {
                k
                for rs in by_modes.values()
                if len(rs) > 1
                for k in keys
                if k.startswith("shaping.") and k not in _SUBPOLICY_KEYS and _differs(k, rs)
            }
        )
        if differ:
            notes.append(
                "runs of this group differ in config key(s) "
                + ", ".join(f"`{k}`" for k in differ)
                + " besides the seed: they are pooled as if they were seeds of one experiment."
            )
    modes = _ordered_modes(m for r in runs for m in r.modes)
    thresholds = THRESHOLDS if optimum is not None else ()

    per_mode = {}
    for mode in modes:
        rs = [w["modes"][mode] for w in rows if mode in w["modes"]]
        entry = {"n": len(rs)}
        for key, _, _ in thresholds:
            entry[key] = summarize_values([r.modes[mode].get(key) for r in rs], [r.budget for r in rs])
        entry["auc"] = summarize_values([r.modes[mode]["auc"] for r in rs])
        entry["final_return"] = summarize_values([r.modes[mode]["final_return"] for r in rs])
        gaps = [r.modes[mode]["potential_gap"] for r in rs if "potential_gap" in r.modes[mode]]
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
                ratios[key][mode] = paired_ratio(
                    [w["modes"][mode].modes[mode].get(key) for w in ws],
                    [w["modes"]["none"].modes["none"].get(key) for w in ws],
                    [w["modes"][mode].budget for w in ws],
                    [w["modes"]["none"].budget for w in ws],
                )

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
                entry["at_first_eval"] = sum(
                    v is not None and v <= w["modes"]["none"].curves["none"][0][0] for w, (v, _) in pairs
                )
            to_none[mode] = entry

    # Drumming runs: frames to reach validation F1 levels (from each run's evaluations), paired vs none.
    drum = {}
    # every (seed, mode)'s evaluations, read once (a blend folder's are in its nested runs' metrics.json)
    evals = {(i, m): _f1_evals(w["modes"][m], m, root) for i, w in enumerate(rows) for m in w["modes"]}
    for level in f1_levels:
        key = f"frames_to_f1_{level:g}"
        reach = {
            (i, m): _frames_to_f1(w["modes"][m], m, level, evals[i, m]) for i, w in enumerate(rows) for m in w["modes"]
        }
        reach = {k: v for k, v in reach.items() if v is not _NO_F1}
        if not reach:
            continue
        drum[key] = {}
        for mode in modes:
            ws = [(i, w) for i, w in enumerate(rows) if (i, mode) in reach]
            if not ws:
                continue
            vals = [reach[i, mode] for i, _ in ws]
            budg = [w["modes"][mode].budget for _, w in ws]
            entry = {
                "summary": summarize_values(vals, budg),
                "final_f1": float(np.mean([_final_f1(w["modes"][mode], mode, evals[i, mode]) for i, w in ws])),
            }
            base = [(i, w) for i, w in ws if (i, "none") in reach]
            if mode != "none" and base:
                entry["ratio"] = paired_ratio(
                    [reach[i, mode] for i, _ in base],
                    [reach[i, "none"] for i, _ in base],
                    [w["modes"][mode].budget for _, w in base],
                    [w["modes"]["none"].budget for _, w in base],
                )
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
        notes.append(
            "the runs' evaluation grids differ: curves were linearly interpolated onto a common grid up "
            "to the shortest run."
        )
    identical = bool(curves) and all(
        len(c["runs"]) > 1 and np.all(np.ptp(c["runs"], axis=0) == 0) for c in curves.values()
    )
    if identical:
        notes.append(
            f"all {len(runs)} runs give identical curves: the seed changes nothing for `{first.algo}` "
            f"here (deterministic), so the CIs collapse to a point and the seeds are not independent "
            f"samples."
        )

    # Best blending mode: lowest (censored) mean steps to 99 %, ties broken by more seeds reaching it, then AUC.
    # Without an optimum: lowest (censored) mean x to reach none's final return, same tie-breaks. Drumming runs are
    # judged by their task's own measure instead (frames to validation F1): their return can be highest at frame 0,
    # where an untrained arm stays still and pays no effort cost, so frames to a return level say little there.
    cands = [m for m in modes if is_blend(m)]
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
        "algo": first.algo,
        "env": first.env,
        "subreward": first.subreward,
        "x_unit": first.x_unit,
        "n_runs": len(runs),
        "n_rows": len(rows),
        "seeds": seeds,
        "n_seeds": len(set(seeds)),
        "optimal_return": optimum,
        "budgets": budgets,
        "modes": modes,
        "stats": per_mode,
        "ratios": ratios,
        "to_none_final": to_none,
        "drum": drum,
        "f1_levels": tuple(f1_levels) if drum else (),
        "f1_curves": _f1_curves(evals, modes) if drum else {},
        "curves": curves,
        "best_blend": best,
        "best_by": best_by,
        "notes": notes,
        "runs": runs,
        "rows": rows,
        "first_run": min(runs, key=lambda r: (not (r.run_dir / "subpolicies.pt").is_file(), r.seed, str(r.run_dir))),
        # single-mode folders: the `none` ones name no sub-policies, the shaped ones of the same sweep do
        "subpolicies": next((r.subpolicies for r in runs if r.subpolicies), None),
        "taxi": not neural,
        "subpolicy_cost": _neural_subpolicies(runs, root) if neural else None,
        "gpi_critic_frames": _gpi_critic_frames(runs, root) if neural else {},
    }


def aggregate(runs: list[Run], root=None, f1_levels=F1_LEVELS) -> list[dict]:
    """Group ``runs`` (from :func:`collect_runs`) by ``(algo, env)`` and compute every statistic of the report.

    Runs trained on a sub-reward (``metrics.json`` ``subreward``, neural sub-policies) form groups of their own, and
    so do Taxi runs whose sub-policies were made differently (:func:`_by_subpolicies`; ``subpolicy_setting`` names
    it, None when the group has one way only).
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
    groups: dict[tuple[str, str, str], list[Run]] = {}
    for r in runs:  # a run trained on a sub-reward (a neural sub-policy) is not a seed of the full-reward group
        groups.setdefault((r.algo, r.env, r.subreward or ""), []).append(r)
    out = []
    for k in sorted(groups):
        for setting, rs in _by_subpolicies(groups[k]):
            g = _group(rs, None if root is None else Path(root), f1_levels)
            g["subpolicy_setting"] = setting
            out.append(g)
    return out


def _subpolicy_setting(run: Run) -> str | None:
    """How a Taxi run's sub-policies were made (``soft_vi``, ``tabular_soft_q``, ``tabular_soft_q, uniform starts``:
    ``metrics.json``'s ``subpolicies`` algo and start); None without them (``none`` only, or a neural run)."""
    sub = run.subpolicies or {}
    if not sub.get("algo"):
        return None
    start = sub.get("start") or "env"
    return sub["algo"] + ("" if start == "env" else f", {start} starts")


def _by_subpolicies(runs: list[Run]) -> list[tuple[str | None, list[Run]]]:
    """One ``(algo, env)`` group split by how its sub-policies were made, when its runs made them in several ways
    (a benchmark of exact and learned sub-policies): ``[(setting or None, runs)]``. Runs without sub-policies (a
    sweep's ``none`` folders) join every part, as the reference each part's ratios need."""
    settings = sorted({s for s in map(_subpolicy_setting, runs) if s is not None})
    if len(settings) < 2:
        return [(None, runs)]
    return [(s, [r for r in runs if _subpolicy_setting(r) in (s, None)]) for s in settings]
