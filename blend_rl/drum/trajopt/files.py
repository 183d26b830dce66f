"""``trajectory.npz`` (:data:`~blend_rl.drum.trajopt.setup.FORMAT`, ``blend_rl.drum.trajectory`` version 1):
:func:`save_trajectory` / :func:`load_trajectory`, through :class:`blend_rl.versioned.FileFormat`."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from blend_rl.drum.trajopt.optimise import TrajOptResult
from blend_rl.drum.trajopt.setup import FORMAT, TRAIN_HINT, DrumSetup, TrajectoryError, TrajOptSettings
from blend_rl.envs.drumkit.score import Score

# ------------------------------------------------------------------------------------------------ files


def kit_dict(setup: DrumSetup) -> dict[str, Any]:
    return json.loads(json.dumps(asdict(setup.kit)))


def save_trajectory(
    path: str | os.PathLike[str], setup: DrumSetup, result: TrajOptResult, settings: TrajOptSettings
) -> None:
    """Write ``trajectory.npz`` (see the module docstring)."""
    meta = {
        "score": result.score.to_dict(),
        "kit": kit_dict(setup),
        "dt": setup.dt,
        "count_in_s": setup.count_in_s,
        "tail_s": setup.tail_s,
        "styles": [setup.style_names[nt.pad][s] for nt, s in zip(result.score.notes, result.styles, strict=False)],
        "settings": asdict(settings),
        "skills": None if setup.skills_path is None else str(setup.skills_path),
        "feedforward": settings.feedforward,
        "stroke_gains": result.gains,
    }
    arrays = {"targets": result.targets, "plan": result.plan, "shifts": result.shifts, "meta": json.dumps(meta)}
    FORMAT.save_npz(arrays, path)


@dataclass
class StoredTrajectory:
    """A trajectory read back by :func:`load_trajectory`."""

    path: Path
    targets: np.ndarray
    plan: np.ndarray
    shifts: np.ndarray
    meta: dict[str, Any]

    @property
    def score(self) -> Score:
        return Score.from_dict(self.meta["score"])


def load_trajectory(path: str | os.PathLike[str]) -> StoredTrajectory:
    """Read and check a ``trajectory.npz``; :class:`TrajectoryError` naming the file and the fix otherwise."""
    path = Path(path)
    fix = f"recreate it with `{TRAIN_HINT}`"
    if not path.is_file():
        raise TrajectoryError(f"trajectory file {path} does not exist; {fix}")
    data = FORMAT.load_npz(path, fix=fix)  # unreadable, another format or version: one TrajectoryError line
    for key in ("targets", "plan", "shifts", "meta"):
        if key not in data:
            raise TrajectoryError(f"{path} has no array {key!r}, so it is not a trajectory file; {fix}")
    try:
        meta = json.loads(str(data["meta"][()]))
    except (ValueError, TypeError) as exc:
        raise TrajectoryError(f"{path}: array 'meta' is not valid JSON ({exc}); {fix}") from exc
    if not isinstance(meta, dict):
        raise TrajectoryError(f"{path}: array 'meta' is not a JSON object; {fix}")
    targets = np.asarray(data["targets"], dtype=np.float64)
    plan = np.asarray(data["plan"], dtype=np.float64)
    if targets.ndim != 2 or plan.shape != (targets.shape[0] + 1, targets.shape[1]):
        raise TrajectoryError(f"{path}: targets {targets.shape} and plan {plan.shape} do not fit together; {fix}")
    if not (np.all(np.isfinite(targets)) and np.all(np.isfinite(plan))):
        raise TrajectoryError(f"{path}: targets or plan contain NaN/inf; {fix}")
    try:
        Score.from_dict(meta["score"])
    except Exception as exc:
        raise TrajectoryError(f"{path}: the stored score cannot be read ({exc}); {fix}") from exc
    return StoredTrajectory(path, targets, plan, np.asarray(data["shifts"], dtype=np.float64), meta)
