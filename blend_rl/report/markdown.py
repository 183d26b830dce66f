"""``report.md``: the markdown of every group (:func:`write_report` also writes the group's PNGs)."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import numpy as np

from blend_rl.curves import threshold
from blend_rl.errors import BlendError
from blend_rl.report.aggregate import F1_LEVELS, THRESHOLDS, aggregate
from blend_rl.report.collect import NoRunsError, _collect
from blend_rl.report.modes import BLEND_MODES, ZERO_SHOT, is_blend, is_zero_shot
from blend_rl.report.plots import LOCATIONS, ZOOM_ABOVE, ZOOM_BELOW, _safe, plot_curves, plot_f1_curves, plot_policy_map
from blend_rl.report.stats import N_RESAMPLES
from blend_rl.run_folder import atomic_write_text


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


RATIO_TEXT = (
    "Ratio of means, mean(mode) / mean(none) over the seeds both ran, with a paired 95 % bootstrap CI "
    "over seeds; < 1 means fewer steps than learning from scratch. Never-reached seeds are censored at "
    "the budget: `≥` marks a lower bound (the mode was censored), `≤` an upper bound (`none` was "
    "censored), `?` both (the true ratio can be either side); `–` when neither ever reached it. The "
    "per-seed counts compare each seed's own pair and need no censoring assumption."
)


TO_NONE_TEXT = (
    "Threshold-free comparison: for each seed, the first evaluation point where the mode's curve reaches "
    "the final evaluation return of the same seed's `none` run (learning from scratch), censored at the "
    "budget when never reached (`never` per seed, `≥` on the statistics). `none` itself is the "
    "reference: the first point where it reaches its own final return. Ratio of means, mean(mode) / "
    "mean(none) over the seeds that ran both, with a paired 95 % bootstrap CI over seeds; < 1 means "
    "the mode gets there in fewer {unit}. `≥` marks a lower bound (the mode was censored), `≤` an upper "
    "bound (`none` was censored), `?` both."
)


def _mode_label(mode: str) -> str:
    return f"`{mode}`" + (" (zero-shot)" if is_zero_shot(mode) else "")


def _subpolicy_line(g: dict) -> str:
    cost = g["subpolicy_cost"]
    unit = g["x_unit"]
    if not cost["known"]:
        why = f" ({cost['reason']})" if cost["reason"] else ""
        return f"- sub-policies' own training {unit}: **unknown**{why}; not counted in the x axis or the ratios"
    sub_unit = cost["x_unit"] or unit
    parts = ", ".join(f"`{f['name']}` {f['budget']:,} (`{f['path']}`)" for f in cost["folders"])
    shared = (
        f"; shared: each folder serves up to {cost['users']} run folders of this group, so the seeds do not "
        f"vary the sub-policies"
        if cost.get("users", 0) > 1
        else ""
    )
    return (
        f"- sub-policies' own training (the sub-policy run folders the runs name): **{cost['total']:,} "
        f"{sub_unit}** in all ({parts}){shared}; **not counted** in the x axis or the ratios, reported "
        f"separately"
    )


def _gpi_critics_line(frames: dict, unit: str) -> str:
    """What GPI's successor critics cost beside the sub-policies' training (``shaping.gpi_frames``)."""
    parts = ", ".join(f"`{m}` {' / '.join(f'{f:,}' for f in v)}" for m, v in frames.items())
    return (
        f"- successor critics of GPI ({parts} task-env {unit} per run, collected by the sub-policies, "
        f"`shaping.gpi_frames`): the zero-shot `gpi`'s flat curve starts at them; a learner's x axis (`gpi_init`) "
        f"does not include them"
    )


def _drum_markdown(g: dict) -> list[str]:
    """Drumming groups: frames to reach validation F1 levels per mode, and the paired ratio to ``none``."""
    if not g.get("drum"):
        return []
    unit = g["x_unit"]
    lines = [
        f"### {unit.capitalize()} to reach validation onset F1 (drumming, paired per seed)",
        "",
        (
            f"First evaluation at which the mean onset F1 on the fixed validation scores reached the level "
            f"(`never`: not within the budget, censored at it). Sub-policy {unit} are not counted here."
        ),
        "",
        "| level | mode | reached | mean [CI] | per seed | final F1 | ratio vs `none` [95 % CI] | "
        "CI excludes 1? | censored seeds (mode / none) | per seed: faster / slower / tie / neither reached | "
        "verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, per_mode in g["drum"].items():
        level = key.removeprefix("frames_to_f1_")
        for mode, e in per_mode.items():
            s = e["summary"]
            head = (
                f"| F1 {level} | {_mode_label(mode)} | {s['n_reached']}/{s['n']} | {_stat(s, 'mean')} | "
                f"{_per_seed(s['values'])} | {_num(e['final_f1'])} |"
            )
            r = e.get("ratio")
            lines.append(f"{head} {_ratio_cells(r)}" if r else f"{head} 1 (reference) | | | | |")
    lines.append("")
    if g.get("f1_png"):
        lines += [
            f"![validation F1]({g['f1_png']})",
            "",
            (
                f"*Validation onset F1 ({g['f1_png']}): mean over seeds of each mode's F1 on the fixed validation "
                f"scores at every evaluation, 95 % bootstrap band; dashed lines: the levels above; dotted: "
                f"zero-shot modes (one evaluation, drawn flat).*"
            ),
            "",
        ]
    return lines


def _to_none_markdown(g: dict) -> list[str]:
    unit = g["x_unit"]
    lines = [f"### {unit.capitalize()} to reach the unshaped run's final evaluation return (paired per seed)", ""]
    tn = g["to_none_final"]
    if not tn:
        return lines + ["No `none` run (or no curves.csv) in this group: nothing to compare against.", ""]
    lines += [
        TO_NONE_TEXT.format(unit=unit),
        "",
        (
            "| mode | reached | mean [CI] | IQM [CI] | per seed (seeds) | ratio vs `none` [95 % CI] | "
            "CI excludes 1? | censored seeds (mode / none) | per seed: faster / slower / tie / neither reached "
            "| verdict |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for mode, e in tn.items():
        s = e["summary"]
        seeds = ", ".join(str(x) for x in e["seeds"])
        head = (
            f"| {_mode_label(mode)} | {s['n_reached']}/{s['n']} | {_stat(s, 'mean')} | {_stat(s, 'iqm')} | "
            f"{_per_seed(s['values'])} ({seeds}) |"
        )
        r = e.get("ratio")
        if r is None:
            lines.append(f"{head} 1 (reference) | | | | |")
            continue
        lines.append(f"{head} {_ratio_cells(r)}")
    lines.append("")
    first = tn.get("none", {}).get("at_first_eval", 0)
    if first:
        lines += [
            f"Note: in {first} of {tn['none']['summary']['n']} seeds `none`'s first evaluation already has a "
            f"return at least its final one (the return did not rise while it learned), so {unit} to reach "
            f"it say little about learning speed there"
            + (
                "; the best blending mode of a drumming group is chosen by validation F1 instead."
                if g.get("drum")
                else "."
            ),
            "",
        ]
    return lines


def _group_markdown(g: dict, curve_png: str | None, map_png: str | None, map_note: str | None) -> list[str]:
    unit = g["x_unit"]
    opt = g["optimal_return"]
    budget = "/".join(f"{b:,}" for b in g["budgets"])
    sub_reward = f" (sub-reward `{g['subreward']}`)" if g.get("subreward") else ""
    if g.get("subpolicy_setting"):
        sub_reward += f", sub-policies `{g['subpolicy_setting']}`"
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
        lines.append(
            f"- optimal return: **{opt:.3f}**; 99 % threshold {threshold(opt, 0.99):.3f}, 95 % threshold "
            f"{threshold(opt, 0.95):.3f}"
        )
    else:
        lines.append(
            f"- optimal return: **unknown** (`optimal_return` is null): the optimum-based thresholds "
            f"(steps to 99 % / 95 %), their columns and their ratios are skipped; modes are compared by "
            f"{unit} to reach the unshaped (`none`) run's final evaluation return instead"
        )
    lines.append(f"- budget: {budget} {unit} per composite learner (x axis: {unit})")
    sub = g["subpolicies"]
    if sub:
        lines.append(
            f"- sub-policies ({', '.join(sub.get('names', []))}): {sub.get('source')}, "
            f"{sub.get('algo')}, {sub.get('steps'):,} {unit} each (not counted in the x axis)"
        )
    if g.get("subpolicy_cost") is not None:
        lines.append(_subpolicy_line(g))
    if g.get("gpi_critic_frames"):
        lines.append(_gpi_critics_line(g["gpi_critic_frames"], unit))
    st = g["stats"]
    if g["best_blend"]:
        b = g["best_blend"]
        cands = ", ".join(f"`{m}`" for m in st if is_blend(m))
        if g["best_by"] == "steps_to_99pct":
            s99 = st[b]["steps_to_99pct"]
            text = (
                f"- **best blending mode: `{b}`** (lowest mean steps to 99 % among "
                f"{cands}: {_stat(s99, 'mean')} {unit}, "
                f"reached in {s99['n_reached']}/{s99['n']} seeds)"
            )
            r = g["ratios"].get("steps_to_99pct", {}).get(b)
            if r:
                text += f"; vs `none`: ratio {_ratio_text(r)}, {r['verdict']}"
        elif g["best_by"] == "to_none_final":
            e = g["to_none_final"][b]
            s = e["summary"]
            text = (
                f"- **best blending mode: `{b}`** (lowest mean {unit} to reach `none`'s final return among "
                f"{cands}: {_stat(s, 'mean')} {unit}, reached in {s['n_reached']}/{s['n']} seeds)"
            )
            r = e.get("ratio")
            if r:
                text += f"; vs `none`: ratio {_ratio_text(r)}, {r['verdict']}"
        elif g["best_by"].startswith("frames_to_f1_"):
            e = g["drum"][g["best_by"]][b]
            s = e["summary"]
            level = g["best_by"].removeprefix("frames_to_f1_")
            text = (
                f"- **best blending mode: `{b}`** (lowest mean {unit} to validation F1 {level}, the highest "
                f"F1 level of the report that a blending mode reached, among {cands}: {_stat(s, 'mean')} {unit}, "
                f"reached in {s['n_reached']}/{s['n']} seeds; final F1 {_num(e['final_f1'])})"
            )
            r = e.get("ratio")
            if r:
                text += f"; vs `none`: ratio {_ratio_text(r)}, {r['verdict']}"
        elif g["best_by"] == "final_f1":
            levels = ", ".join(k.removeprefix("frames_to_f1_") for k in g["drum"])
            final = next(iter(g["drum"].values()))
            text = (
                f"- **best blending mode: `{b}`** by mean final validation F1 ({_num(final[b]['final_f1'])}"
                f"; `none`: {_num(final['none']['final_f1']) if 'none' in final else 'not run'}); no blending "
                f"mode reached any F1 level of the report ({levels}) in any seed"
            )
        else:
            what = "reached 99 % within the budget" if opt is not None else "reached `none`'s final return"
            text = (
                f"- **best blending mode: `{b}`** by mean AUC ({_num(st[b]['auc']['mean'])}); no blending mode "
                f"{what} in any seed"
            )
        lines.append(text)
    else:
        lines.append(f"- no blending mode ({', '.join(BLEND_MODES)}) in these runs")
    for note in g["notes"]:
        lines.append(f"- note: {note}")
    lines.append("")

    if opt is not None:
        lines += [
            f"### Per-mode results ({unit})",
            "",
            (
                "| mode | 99 % reached | 99 % mean [CI] | 99 % IQM [CI] | 95 % reached | 95 % mean [CI] | "
                "95 % IQM [CI] | AUC mean [CI] | AUC IQM [CI] | final return mean [CI] | final IQM |"
            ),
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for mode in g["modes"]:
            e = st[mode]
            s99, s95 = e["steps_to_99pct"], e["steps_to_95pct"]
            lines.append(
                f"| {_mode_label(mode)} | {s99['n_reached']}/{s99['n']} | {_stat(s99, 'mean')} | "
                f"{_stat(s99, 'iqm')} | {s95['n_reached']}/{s95['n']} | {_stat(s95, 'mean')} | "
                f"{_stat(s95, 'iqm')} | {_stat(e['auc'], 'mean')} | {_stat(e['auc'], 'iqm')} | "
                f"{_stat(e['final_return'], 'mean')} | {_num(e['final_return']['iqm'])} |"
            )
        order = ", ".join(str(w["seed"]) for w in g["rows"])
        lines += [
            "",
            (f"Per-seed steps to threshold (run order: seeds {order}; `never` = not reached within the budget):"),
            "",
            "| mode | to 99 % | to 95 % |",
            "|---|---|---|",
        ]
        for mode in g["modes"]:
            e = st[mode]
            lines.append(
                f"| `{mode}` | {_per_seed(e['steps_to_99pct']['values'])} | "
                f"{_per_seed(e['steps_to_95pct']['values'])} |"
            )
    else:
        lines += [
            f"### Per-mode results ({unit})",
            "",
            "Optimum unknown: no steps-to-threshold columns.",
            "",
            "| mode | seeds | AUC mean [CI] | AUC IQM [CI] | final return mean [CI] | final IQM |",
            "|---|---|---|---|---|---|",
        ]
        for mode in g["modes"]:
            e = st[mode]
            lines.append(
                f"| {_mode_label(mode)} | {e['n']} | {_stat(e['auc'], 'mean')} | {_stat(e['auc'], 'iqm')} "
                f"| {_stat(e['final_return'], 'mean')} | {_num(e['final_return']['iqm'])} |"
            )
    gaps = {m: st[m]["potential_gap"] for m in g["modes"] if "potential_gap" in st[m]}
    if gaps:
        lines += [
            "",
            "Potential gap (mean over seeds of E_start |Φ − V*|): "
            + ", ".join(f"`{m}` {v:.3f}" for m, v in gaps.items()),
        ]
    lines.append("")

    if opt is not None:
        lines += ["### Ratio of steps-to-threshold to `none` (paired per seed)", ""]
        if not any(g["ratios"].values()):
            lines += ["No run of this group has both `none` and another mode: no paired ratios.", ""]
        else:
            lines += [
                RATIO_TEXT,
                "",
                (
                    "| mode | threshold | ratio [95 % CI] | CI excludes 1? | censored seeds (mode / none) | "
                    "per seed: faster / slower / tie / neither reached | verdict |"
                ),
                "|---|---|---|---|---|---|---|",
            ]
            for key, _, label in THRESHOLDS:
                for mode, r in g["ratios"].get(key, {}).items():
                    lines.append(f"| {_mode_label(mode)} | {label} | {_ratio_cells(r)}")
            lines.append("")

    lines += _to_none_markdown(g)
    lines += _drum_markdown(g)

    lines += ["### Figures", ""]
    if curve_png and opt is not None:
        lines += [
            f"![learning curves]({curve_png})",
            "",
            (
                f"*Learning curves ({curve_png}): mean exact return of each mode's greedy policy over "
                f"{g['n_rows']} run(s), shaded 95 % bootstrap CI across seeds; dashed black: optimal return, "
                f"dashed grey: 99 % threshold; dotted: zero-shot modes; coloured dashes: a mode whose mean curve "
                f"equals an earlier one's (named in the legend). Left: full range on a symlog y axis "
                f"(linear within ±10), since early returns near −20 000 would squash everything else. Right: y "
                f"clipped to [optimal − {ZOOM_BELOW:.0f}, optimal + {ZOOM_ABOVE:.0f}], curves below it leave "
                f"the panel.*"
            ),
            "",
        ]
    elif curve_png:
        lines += [
            f"![learning curves]({curve_png})",
            "",
            (
                f"*Learning curves ({curve_png}): mean evaluation return of each mode (deterministic policy) "
                f"vs {unit}, over the seeds holding that mode (counts in the legend), shaded 95 % bootstrap CI "
                f"across seeds; linear y range from the data; no optimal line (the optimum is unknown).*"
            ),
            "",
        ]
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
    return (
        f"{'–' if none_info else _ratio_text(r)} | {ex} | {r['censored_num']} / {r['censored_den']} of "
        f"{r['n']} | {ps['faster']} / {ps['slower']} / {ps['tie']} / {ps['unknown']} | {r['verdict']} |"
    )


def _ratio_text(r: dict) -> str:
    mark = {"exact": "", "lower": "≥", "upper": "≤", "unknown": "?"}[r["kind"]]
    return f"{mark}{_num(r['ratio'])}{_ci(r['ci'])}"


def _header(root, runs: list, groups: list, skipped: list) -> list[str]:
    neural = [g for g in groups if g["optimal_return"] is None]
    lines = [
        "# Taxi blending report" if not neural else "# Blending report",
        "",
        f"Source: `{root}`: {len(runs)} run(s) in {len(groups)} group(s) (algo, env; a Taxi group also by how its "
        "sub-policies were made, where that varies).",
        "",
        (
            "How to read it: steps to 99 % / 95 % are the first evaluation point where the greedy policy's exact "
            "expected return reaches that fraction of the optimal return (`blend_rl.curves.threshold`). "
            "IQM = interquartile mean (`scipy.stats.trim_mean(x, 0.25)`; with fewer than 4 seeds it trims nothing "
            "and equals the mean). [CI] = 95 % percentile bootstrap over seeds (`scipy.stats.bootstrap`, "
            f"{N_RESAMPLES:,} resamples); with few seeds these intervals are optimistic, with one seed none is "
            "given. **Censoring:** a threshold never reached within the budget counts as the budget and the "
            "statistic is then a lower bound, marked `≥` (its CI too is a CI of the bound); `reached` counts the "
            "seeds that actually reached it. The IQM loses its `≥` when all censored seeds fall in the trimmed "
            f"top quarter. Zero-shot modes ({', '.join(ZERO_SHOT)}) do not learn: their curves are flat and their "
            "steps are 0 or never. A mode with a suffix is that mode under the run's shaping options: `+ec` "
            "`shaping.entropy_correction=true`, `[b_1,...]` `shaping.weights`, `~fade` `shaping.scale_fade`."
        ),
        "",
        (
            "Every group also gets a threshold-free comparison: the x (steps, iterations or frames) at which a "
            "mode's curve first reaches the final evaluation return of the same seed's `none` run, censored at the "
            "budget, and its paired ratio to `none`'s own. Runs are paired across folders by seed: a Taxi folder "
            "holds every mode, a neural folder one mode (`shaping.modes[0]`)."
        ),
    ]
    if neural:
        lines += [
            "",
            (
                "Neural groups (" + ", ".join(f"`{g['algo']}` on `{g['env']}`" for g in neural) + "): the "
                "optimal return is unknown, so the steps-to-99 % / 95 % columns and ratios are skipped and "
                "only the threshold-free comparison is given; x is env frames; no policy map. The "
                "sub-policies' own training frames are not counted in the x axis or the ratios: they are "
                "listed separately per group (or `unknown` when their run folders cannot be found)."
            ),
        ]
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
        raise BlendError(
            f"passenger and destination are both {passenger}: Taxi never visits such states (the "
            f"episode ends on delivery); pick a different destination"
        )
    roots = [Path(r) for r in ([root] if isinstance(root, (str, Path)) else root)]
    for r in roots:
        if not r.is_dir():
            raise NoRunsError(f"{r} is not a folder")
    runs, skipped = [], []
    for r in roots:  # several folders: one study's sweeps (e.g. a later mode's learners beside the first sweep's)
        got, problems = _collect(r)
        runs += got
        skipped += problems
    runs.sort(key=lambda r: (r.algo, r.env, r.seed, str(r.run_dir)))
    root = roots[0]
    if not runs:
        extra = f" ({len(skipped)} unreadable: {'; '.join(skipped)})" if skipped else ""
        raise NoRunsError(
            f"no metrics.json found anywhere below {root}{extra}. Produce runs with e.g. "
            f"`python train.py -m seed=0,1,2 hydra.sweep.dir={root}`."
        )
    out = Path(out) if out is not None else root
    out.mkdir(parents=True, exist_ok=True)
    groups = aggregate(runs, root, f1_levels)
    lines = _header(", ".join(f"{r}" for r in roots), runs, groups, skipped)
    for g in groups:
        stem = f"{_safe(g['algo'])}_{_safe(g['env'])}" + (f"_{_safe(g['subreward'])}" if g.get("subreward") else "")
        if g.get("subpolicy_setting"):
            stem += f"_subs_{_safe(g['subpolicy_setting'])}"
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
            map_note = (
                f"greedy action in each taxi cell of seed {first.seed} (`{first.run_dir}`), passenger "
                f"{where}, destination {destination}; arrows are moves, P/D pick-up/drop-off; red arrows "
                f"drive into a wall (no move, wall penalty), orange letters are illegal pick-ups/drop-offs. "
                f"Panels: each sub-policy, the naive Q-sum (argmax of Σ Q_i, i.e. the average's argmax), "
                f"the blended composite; titles give each policy's exact return on the full reward."
            )
            if missing:
                map_note += " Missing: " + "; ".join(missing) + "."
            map_png = map_path.name
        else:
            map_note, map_png = "; ".join(missing) + f" in `{first.run_dir}`.", None
        lines += _group_markdown(g, curve_png, map_png, map_note)
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines).rstrip() + "\n")
    return path
