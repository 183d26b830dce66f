"""Learning-curve summaries shared by every experiment and the report.

A curve is a pair of arrays ``(x, y)``: env steps (or iterations) and the evaluated return there.
"""

from __future__ import annotations

import numpy as np


def threshold(optimal: float, fraction: float) -> float:
    """The return that counts as reaching ``fraction`` of ``optimal``.

    ``optimal - (1 - fraction) * |optimal|``, which is ``fraction * optimal`` for a positive optimum and stays
    meaningful for a negative one (noisy Taxi's optimal return is negative: 99 % of it must not be *above* it).
    """
    return float(optimal) - (1.0 - fraction) * abs(float(optimal))


def steps_to(x, y, target: float) -> int | None:
    """The first ``x`` at which ``y >= target`` (a small tolerance absorbs round-off), or None if never."""
    y = np.asarray(y, dtype=float)
    hit = np.nonzero(y >= target - 1e-9 * max(1.0, abs(target)))[0]
    return int(np.asarray(x)[hit[0]]) if len(hit) else None


def auc(x, y) -> float:
    """Normalised area under the curve: the trapezoid integral divided by the x-range (a mean return).

    A constant curve has an AUC equal to its value, so AUCs of runs with different budgets stay comparable.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(x) < 2 or x[-1] == x[0]:
        return float(y.mean())
    return float(np.trapezoid(y, x) / (x[-1] - x[0]))


def summarize(x, y, optimal: float) -> dict:
    """The per-mode entries of ``metrics.json``."""
    return {
        "steps_to_99pct": steps_to(x, y, threshold(optimal, 0.99)),
        "steps_to_95pct": steps_to(x, y, threshold(optimal, 0.95)),
        "auc": auc(x, y),
        "final_return": float(np.asarray(y)[-1]),
    }
