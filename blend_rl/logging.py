"""Scalar logging to TensorBoard (and optionally a flat CSV), with hyperparameters.

Tag scheme (stable: scripts and dashboards may rely on it):

* ``eval/...``     exact evaluation of the current greedy policy, e.g. ``eval/return/<mode>``;
* ``train/...``    learner statistics, e.g. ``train/td_abs/<mode>``, ``train/sub/<name>/return``;
* ``shaping/...``  potential diagnostics, e.g. ``shaping/potential_gap/<mode>``;
* ``time/...``     throughput and wall-clock, e.g. ``time/steps_per_s``;
* ``pretrain/...`` demonstration pre-training of neural runs (x-axis: pre-training updates).

The step axis is env steps per learner (Q-learning) or iterations (soft value iteration).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any, Mapping

from omegaconf import DictConfig, OmegaConf

BACKENDS = ("tensorboard", "csv")


def flatten_config(cfg: DictConfig | Mapping, prefix: str = "") -> dict[str, Any]:
    """Flatten a config into ``{"algo.alpha": 0.1, ...}`` with TensorBoard-friendly values."""
    data = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    out: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_config(value, prefix=f"{name}."))
        elif isinstance(value, (int, float, str, bool)):
            out[name] = value
        else:  # lists, None: hparams accept only scalars and strings
            out[name] = str(value)
    return out


def _after_existing_event_files(run_dir: Path) -> None:
    """Wait (at most a second) until a new events file's name sorts after those already in ``run_dir``.

    TensorBoard reads a folder's event files in name order, and a resumed session's purge applies to what it read
    before. The name is ``events.out.tfevents.<whole seconds>.<host>.<pid>.<counter>``: a session started within
    the same second as an earlier one (an in-process resume) could sort before it (counter 10 < 9 as text), and
    TensorBoard would then purge the wrong stretch.
    """
    stamps = []
    for path in run_dir.glob("events.out.tfevents.*"):
        try:
            stamps.append(int(path.name.split(".")[3]))
        except (IndexError, ValueError):
            continue
    while stamps and int(time.time()) <= max(stamps):
        time.sleep(0.05)


class Logger:
    """Writes scalars to the configured backends in ``run_dir``.

    Args:
        run_dir: the run folder; TensorBoard events go directly into it (``tensorboard --logdir outputs``).
        backends: any of :data:`BACKENDS`.
        purge_step: when resuming from a checkpoint at this step, TensorBoard hides the events logged at or after
            it by the interrupted run (they are about to be logged again), so curves show no doubled stretch.
    """

    def __init__(self, run_dir: str | Path, backends=("tensorboard",), flush_secs: int = 10,
                 purge_step: int | None = None):
        unknown = sorted(set(backends) - set(BACKENDS))
        if unknown:
            raise ValueError(f"unknown logger backend(s) {unknown}; choose from {list(BACKENDS)}")
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._tb = None
        self._csv = None
        if "tensorboard" in backends:
            from torch.utils.tensorboard import SummaryWriter

            _after_existing_event_files(self.run_dir)

            self._tb = SummaryWriter(log_dir=str(self.run_dir), flush_secs=flush_secs, purge_step=purge_step)
        if "csv" in backends:
            path = self.run_dir / "scalars.csv"
            append = bool(purge_step) and path.is_file()  # a resumed run continues its own file
            self._csv_file = open(path, "a" if append else "w", newline="")
            self._csv = csv.writer(self._csv_file)
            if not append:
                self._csv.writerow(["tag", "step", "value"])

    def scalar(self, tag: str, value: float, step: int) -> None:
        value = float(value)
        if self._tb is not None:
            self._tb.add_scalar(tag, value, step)
        if self._csv is not None:
            self._csv.writerow([tag, int(step), value])

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        for tag, value in values.items():
            self.scalar(tag, value, step)

    def video(self, tag: str, frames, step: int, fps: float = 25) -> None:
        """A ``(T, H, W, 3)`` uint8 clip as a TensorBoard video (IMAGES tab): an animated GIF whose frames last
        ``1 / fps`` s, so it plays at the rate it was rendered at (:func:`blend_rl.video.gif_summary`)."""
        if self._tb is None:
            return
        from blend_rl.video import gif_summary

        self._tb._get_file_writer().add_summary(gif_summary(tag, frames, fps), step)

    def hparams(self, cfg: DictConfig | Mapping, metrics: Mapping[str, float]) -> None:
        """Log the flattened config with summary metrics (TensorBoard's HPARAMS tab), in this run's own event file."""
        if self._tb is None:
            return
        from torch.utils.tensorboard.summary import hparams

        metrics = {k: float(v) for k, v in metrics.items() if v is not None}
        exp, ssi, sei = hparams(flatten_config(cfg), metrics)
        writer = self._tb._get_file_writer()
        for summary in (exp, ssi, sei):
            writer.add_summary(summary)
        for k, v in metrics.items():
            self._tb.add_scalar(k, v, 0)

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
        if self._csv is not None:
            self._csv_file.close()
