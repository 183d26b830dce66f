"""The number a run hands back to Hydra: the objective of hyperparameter sweeps (``hydra/sweeper=optuna``).

:func:`objective` reads the run's ``metrics.json`` content (what :func:`blend_rl.run.run` returns):

* runs with learning curves (``metrics["modes"]``: tabular and neural runs, blend runs with several modes): the
  **final evaluation return** (``modes[m]["final_return"]``, the deterministic policy's mean return at the run's
  last evaluation); with several modes, their **mean**, so that a study on a blend run (``shaping=all``) tunes
  hyperparameters that serve every compared mode alike, not one mode at the others' expense (to tune one mode,
  sweep ``shaping.modes=[value]``);
* ``experiment=drum_trajopt`` (no curves): the held-out onset F1 of the final performance (``eval.f1``).

A run that has no such figure (stopped by SIGTERM before its first evaluation) gives NaN, which the Optuna
sweeper records as a failed trial (``max_failure_rate`` decides whether the study goes on).
"""

from __future__ import annotations

import math
from collections.abc import Mapping


def objective(metrics: Mapping) -> float:
    """Final evaluation return (mean over modes), or the drum F1; NaN when the run has neither."""
    modes = metrics.get("modes")
    if modes:
        finals = [float(m["final_return"]) for m in modes.values() if m.get("final_return") is not None]
        return sum(finals) / len(finals) if finals else math.nan
    f1 = (metrics.get("eval") or {}).get("f1")
    return float(f1) if f1 is not None else math.nan
