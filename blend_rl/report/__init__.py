"""Aggregate Taxi blending runs into a markdown report with learning-curve and policy-map plots.

``python -m blend_rl.report <multirun folder> [--out DIR] [--passenger R] [--destination B] [--f1-levels 0.9 0.95]``
``python -m blend_rl.report compare <round A> <round B> [--mode none] [--labels A B]`` (:func:`compare_rounds`)

Every folder below ``<multirun folder>`` that holds a ``metrics.json`` (written by ``experiment=taxi_blend``) is one
run; runs are grouped by ``(algo, env)``, and Taxi runs also by how their sub-policies were made where that varies
(exact soft VI, learned, uniform starts: ``bench/taxi_blending.py --out``; file names then end in
``_subs_<setting>``). A mode is read under its label for the run's shaping options (``q_init+ec``, ``value[0,1]``,
``value_corrected~fade``: :func:`blend_rl.shaping.modes.variant_label`), so such runs are rows of their own. Per
group the report gives, for every mode, steps to 99 % / 95 % of the optimal return, AUC and final return (mean and
IQM with 95 % percentile-bootstrap CIs over seeds), the paired ratio of each mode's steps-to-threshold to
``none``'s, the best blending mode, learning curves (``curves_<algo>_<env>.png``) and greedy-policy maps of the
first seed (``policy_map_<algo>_<env>.png``).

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

Modules, one job each: :mod:`~blend_rl.report.modes` (mode names and their order), :mod:`~blend_rl.report.stats`
(IQM, bootstrap CIs, paired ratios, verdict rule), :mod:`~blend_rl.report.collect` (run folders to run records),
:mod:`~blend_rl.report.aggregate` (grouping, per-mode statistics, drumming F1), :mod:`~blend_rl.report.plots`
(curves, policy maps), :mod:`~blend_rl.report.markdown` (report.md), :mod:`~blend_rl.report.compare` (the
``compare`` subcommand) and :mod:`~blend_rl.report.cli` (the command line; ``__main__`` runs it).
"""

from __future__ import annotations

from blend_rl.report.aggregate import (
    F1_LEVELS,
    THRESHOLDS,
    _curve_stack,
    _f1_evals,
    _frames_to_f1,
    _group,
    _ordered_modes,
    _seed_rows,
    aggregate,
)
from blend_rl.report.cli import main
from blend_rl.report.collect import (
    NoRunsError,
    Run,
    _collect,
    _read_config,
    _read_curves,
    _resolve_run_folder,
    collect_runs,
)
from blend_rl.report.compare import COMPARE_F1_LEVELS, compare_main, compare_rounds
from blend_rl.report.markdown import _ratio_cells, _ratio_text, write_report
from blend_rl.report.modes import BLEND_MODES, MODE_ORDER, ZERO_SHOT
from blend_rl.report.plots import (
    LOCATIONS,
    _map_walls,
    plot_curves,
    plot_f1_curves,
    plot_policy_map,
)
from blend_rl.report.stats import (
    MIN_VERDICT_SEEDS,
    _iqm_stat,
    _mean_stat,
    _ratio_stat,
    bootstrap_ci,
    iqm,
    paired_ratio,
    summarize_values,
)

__all__ = [
    "BLEND_MODES",
    "COMPARE_F1_LEVELS",
    "F1_LEVELS",
    "LOCATIONS",
    "MIN_VERDICT_SEEDS",
    "MODE_ORDER",
    "THRESHOLDS",
    "ZERO_SHOT",
    "NoRunsError",
    "Run",
    "aggregate",
    "bootstrap_ci",
    "collect_runs",
    "compare_main",
    "compare_rounds",
    "iqm",
    "main",
    "paired_ratio",
    "plot_curves",
    "plot_f1_curves",
    "plot_policy_map",
    "summarize_values",
    "write_report",
    # private helpers other modules and tests use
    "_collect",
    "_curve_stack",
    "_f1_evals",
    "_frames_to_f1",
    "_group",
    "_iqm_stat",
    "_map_walls",
    "_mean_stat",
    "_ordered_modes",
    "_ratio_cells",
    "_ratio_stat",
    "_ratio_text",
    "_read_config",
    "_read_curves",
    "_resolve_run_folder",
    "_seed_rows",
]
