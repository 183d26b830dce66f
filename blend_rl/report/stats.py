"""Statistics over seeds: IQM, percentile-bootstrap CIs, censored summaries, paired ratios and their verdict rule.

A paired ratio gets a verdict only from at least :data:`MIN_VERDICT_SEEDS` paired seeds (see the package docstring).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
N_RESAMPLES = 10_000
IQM_TRIM = 0.25
BOOT_SEED = 0


#: Paired seeds a ratio needs before the report draws a verdict from it (faster / slower, "CI excludes 1").
MIN_VERDICT_SEEDS = 5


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


def bootstrap_ci(
    samples,
    statistic=_mean_stat,
    *,
    paired: bool = False,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOT_SEED,
    axis: int = -1,
) -> tuple:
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
        res = stats.bootstrap(
            samples,
            statistic,
            paired=paired,
            vectorized=True,
            axis=axis,
            confidence_level=confidence,
            n_resamples=n_resamples,
            method="percentile",
            rng=np.random.default_rng(seed),
        )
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
    x = np.array(
        [
            float(v) if v is not None else float(b) if b is not None else math.nan
            for v, b in zip(values, budgets, strict=True)
        ],
        dtype=float,
    )
    n_cens = n - sum(reached)
    out = {
        "n": n,
        "n_reached": int(sum(reached)),
        "values": values,
        "mean": float(x.mean()) if n else math.nan,
        "iqm": iqm(x) if n else math.nan,
        "mean_bound": n_cens > 0,
        "iqm_bound": n_cens > int(IQM_TRIM * n),
    }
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
    kind = {(False, False): "exact", (True, False): "lower", (False, True): "upper"}.get(
        (c_num > 0, c_den > 0), "unknown"
    )
    has_ci = n >= 2 and np.isfinite(lo) and np.isfinite(hi)
    excludes = bool(lo > 1 or hi < 1) if has_ci and n >= MIN_VERDICT_SEEDS else None
    if c_num == n and c_den == n:
        verdict = "no information (neither reached it in any seed)"
    elif n < MIN_VERDICT_SEEDS:
        verdict = (
            f"too few seeds for a verdict: {n} paired seed{'' if n == 1 else 's'} (at least "
            f"{MIN_VERDICT_SEEDS} needed){'' if has_ci else '; no CI (< 2 seeds)'}"
        )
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
    return {
        "ratio": ratio,
        "ci": (lo, hi),
        "n": n,
        "censored_num": c_num,
        "censored_den": c_den,
        "kind": kind,
        "excludes_one": excludes,
        "verdict": verdict,
        "per_seed": {"faster": faster, "slower": slower, "tie": ties, "unknown": unknown},
    }
