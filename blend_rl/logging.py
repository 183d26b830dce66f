"""Scalar logging to TensorBoard, a flat CSV, Weights & Biases and/or MLflow, with hyperparameters and videos.

Backends (``logger.backends``, any number at once, e.g. ``[tensorboard,wandb]``):

* ``tensorboard``: event files directly in the run folder (``tensorboard --logdir outputs``);
* ``csv``: ``<run>/scalars.csv`` (``tag,step,value``);
* ``wandb``: a W&B run in ``<run>/wandb/``; offline unless a project is set (``logger.wandb.project``), so nothing
  leaves the machine by default (``wandb sync <run>/wandb/offline-run-*`` uploads it later). Needs the wandb extra;
* ``mlflow``: an MLflow run in the file store ``<run>/mlruns/`` (``mlflow ui --backend-store-uri <run>/mlruns``)
  or at ``logger.mlflow.tracking_uri``. Needs the mlflow extra.

W&B and MLflow are imported only when chosen. Both get the scalars (x-axis ``step``: frames or steps), the
flattened config as hyperparameters with the summary metrics, the evaluation videos (mp4, also kept in
``<run>/videos/``) and, when the run closes its logger, the run's ``metrics.json`` as an artifact. A resumed run
continues its own W&B / MLflow run (their ids are kept in the run folder).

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
import os
import secrets
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

BACKENDS = ("tensorboard", "csv", "wandb", "mlflow")
WANDB_ID_FILE = ".wandb_run_id"  # in the run folder: a resumed run logs into the same W&B run
MLFLOW_ID_FILE = ".mlflow_run_id"  # likewise for MLflow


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

    def __init__(
        self,
        run_dir: str | Path,
        backends=("tensorboard",),
        flush_secs: int = 10,
        purge_step: int | None = None,
        wandb: Mapping | None = None,
        mlflow: Mapping | None = None,
    ):
        unknown = sorted(set(backends) - set(BACKENDS))
        if unknown:
            raise ValueError(f"unknown logger backend(s) {unknown}; choose from {list(BACKENDS)}")
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._tb = None
        self._csv = None
        self._trackers: list[_Tracker] = []
        if "wandb" in backends:
            self._trackers.append(_WandbTracker(self.run_dir, dict(wandb or {})))
        if "mlflow" in backends:
            self._trackers.append(_MlflowTracker(self.run_dir, dict(mlflow or {})))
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

    @classmethod
    def from_config(
        cls, run_dir: str | Path, logger_cfg: DictConfig | Mapping, purge_step: int | None = None
    ) -> Logger:
        """The logger a run's ``cfg.logger`` describes (backends, flush interval, W&B and MLflow options)."""
        get = logger_cfg.get
        opts = {
            k: (OmegaConf.to_container(v, resolve=True) if isinstance(v, DictConfig) else v)
            for k in ("wandb", "mlflow")
            if (v := get(k)) is not None
        }
        return cls(
            run_dir, list(get("backends", ["tensorboard"])), int(get("flush_secs", 10)), purge_step=purge_step, **opts
        )

    def scalar(self, tag: str, value: float, step: int) -> None:
        value = float(value)
        if self._tb is not None:
            self._tb.add_scalar(tag, value, step)
        if self._csv is not None:
            self._csv.writerow([tag, int(step), value])
        for tracker in self._trackers:
            tracker.scalar(tag, value, int(step))

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        for tag, value in values.items():
            self.scalar(tag, value, step)

    def video(self, tag: str, frames, step: int, fps: float = 25) -> None:
        """A ``(T, H, W, 3)`` uint8 clip: a TensorBoard video (IMAGES tab: an animated GIF whose frames last
        ``1 / fps`` s, so it plays at the rate it was rendered at, :func:`blend_rl.video.gif_summary`), and for
        W&B / MLflow an mp4 in ``<run>/videos/`` that they upload."""
        import numpy as np

        frames = np.asarray(frames, dtype=np.uint8)
        if self._tb is not None:
            from blend_rl.video import gif_summary

            self._tb._get_file_writer().add_summary(gif_summary(tag, frames, fps), step)
        if self._trackers:
            path = _write_mp4(self.run_dir / "videos" / f"{tag.replace('/', '_')}_{int(step):09d}.mp4", frames, fps)
            for tracker in self._trackers:
                tracker.video(tag, path, int(step), int(fps))

    def hparams(self, cfg: DictConfig | Mapping, metrics: Mapping[str, float]) -> None:
        """Log the flattened config with summary metrics (TensorBoard's HPARAMS tab, in this run's own event file;
        W&B's run config and summary; MLflow's params and metrics)."""
        metrics = {k: float(v) for k, v in metrics.items() if v is not None}
        for tracker in self._trackers:
            tracker.hparams(flatten_config(cfg), metrics)
        if self._tb is None:
            return
        from torch.utils.tensorboard.summary import hparams

        exp, ssi, sei = hparams(flatten_config(cfg), metrics)
        writer = self._tb._get_file_writer()
        for summary in (exp, ssi, sei):
            writer.add_summary(summary)
        for k, v in metrics.items():
            self._tb.add_scalar(k, v, 0)

    def close(self) -> None:
        """Flush and close every backend; W&B and MLflow also store the run's ``metrics.json`` (when written)."""
        if self._tb is not None:
            self._tb.close()
        if self._csv is not None:
            self._csv_file.close()
        metrics = self.run_dir / "metrics.json"
        for tracker in self._trackers:
            tracker.close(metrics if metrics.is_file() else None)
        self._trackers = []


def _write_mp4(path: Path, frames, fps: float) -> Path:
    """``(T, H, W, 3)`` uint8 frames as H.264 mp4 in ``path``, atomically (:func:`blend_rl.video.write_video`)."""
    from blend_rl.video import write_video

    path.parent.mkdir(parents=True, exist_ok=True)
    return write_video(path, frames, fps)


def _read_id(path: Path) -> str | None:
    if not path.is_file():
        return None
    return path.read_text().strip() or None


def _write_id(path: Path, run_id: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(run_id + "\n")
    os.replace(tmp, path)


class _Tracker:
    """What an experiment tracker (W&B, MLflow) takes from :class:`Logger`."""

    def scalar(self, tag: str, value: float, step: int) -> None: ...

    def video(self, tag: str, path: Path, step: int, fps: int) -> None: ...

    def hparams(self, params: dict[str, Any], metrics: dict[str, float]) -> None: ...

    def close(self, metrics_file: Path | None) -> None: ...


class _WandbTracker(_Tracker):
    """A W&B run in ``<run>/wandb/``. Mode: ``logger.wandb.mode``, else ``WANDB_MODE``, else online when
    ``logger.wandb.project`` is set and offline otherwise. Scalars of one step go out as one history row, with the
    step in a ``step`` column that every other column is plotted against (so a resumed run, which goes back to its
    checkpoint's frame, keeps its rows instead of W&B dropping them as out of order)."""

    def __init__(self, run_dir: Path, opts: dict):
        try:
            import wandb
        except ImportError as exc:
            raise ValueError(
                f'logger.backends has wandb, which is not installed: pip install -e ".[wandb]" ({exc})'
            ) from exc
        self._wandb = wandb
        project = opts.get("project")
        mode = opts.get("mode") or os.environ.get("WANDB_MODE") or ("online" if project else "offline")
        if mode not in ("online", "offline", "disabled"):
            raise ValueError(f"logger.wandb.mode={mode!r}; choose online, offline or disabled")
        id_file = run_dir / WANDB_ID_FILE
        run_id = _read_id(id_file) or secrets.token_hex(4)  # W&B ids: lowercase letters and digits
        _write_id(id_file, run_id)
        settings = wandb.Settings(console="off", x_disable_stats=True, silent=True)
        self.run = wandb.init(
            dir=str(run_dir),
            project=project or "blend_rl",
            entity=opts.get("entity"),
            group=opts.get("group"),
            tags=list(opts.get("tags") or []) or None,
            name=opts.get("name") or run_dir.name,
            id=run_id,
            mode=mode,
            settings=settings,
            resume="allow" if mode == "online" else None,
            reinit="create_new",
        )
        self.run.define_metric("step")
        self.run.define_metric("*", step_metric="step")
        self._step: int | None = None
        self._row: dict[str, Any] = {}

    def _flush(self) -> None:
        if self._row:
            self.run.log({**self._row, "step": self._step})
        self._row = {}

    def scalar(self, tag, value, step):
        if step != self._step:
            self._flush()
            self._step = step
        self._row[tag] = value

    def video(self, tag, path, step, fps):
        self.scalar(tag, self._wandb.Video(str(path), format="mp4"), step)

    def hparams(self, params, metrics):
        self.run.config.update(params, allow_val_change=True)
        self.run.summary.update(metrics)

    def close(self, metrics_file):
        self._flush()
        if metrics_file is not None:
            artifact = self._wandb.Artifact(f"metrics-{self.run.id}", type="metrics")
            artifact.add_file(str(metrics_file))
            self.run.log_artifact(artifact)
        self.run.finish()


class _MlflowTracker(_Tracker):
    """An MLflow run (experiment ``logger.mlflow.experiment``) in ``logger.mlflow.tracking_uri``, by default the file
    store ``<run>/mlruns/``. MLflow 3 keeps file stores in maintenance mode and refuses them unless
    ``MLFLOW_ALLOW_FILE_STORE=true``; this default sets it (a user's URI, e.g. ``sqlite:///mlflow.db`` or a
    tracking server, is used as it is). Scalars of one step are sent as one batch."""

    def __init__(self, run_dir: Path, opts: dict):
        try:
            from mlflow.tracking import MlflowClient
        except ImportError as exc:
            raise ValueError(
                f'logger.backends has mlflow, which is not installed: pip install -e ".[mlflow]" ({exc})'
            ) from exc
        from mlflow.entities import Metric, Param

        self._metric, self._param = Metric, Param
        uri = opts.get("tracking_uri")
        if not uri:
            uri = (run_dir / "mlruns").resolve().as_uri()
            os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
        self.client = MlflowClient(tracking_uri=uri)
        name = opts.get("experiment") or "blend_rl"
        exp = self.client.get_experiment_by_name(name)
        exp_id = exp.experiment_id if exp is not None else self.client.create_experiment(name)
        id_file = run_dir / MLFLOW_ID_FILE
        run_id = _read_id(id_file)
        if run_id is not None:
            try:
                self.client.get_run(run_id)
                self.client.update_run(run_id, status="RUNNING")
            except Exception:  # not in this store (another tracking URI): a new run
                run_id = None
        if run_id is None:
            run_id = self.client.create_run(exp_id, run_name=opts.get("name") or run_dir.name).info.run_id
            _write_id(id_file, run_id)
        self.run_id = run_id
        self._step: int | None = None
        self._batch: list = []

    def _flush(self) -> None:
        for i in range(0, len(self._batch), 1000):  # MLflow takes at most 1000 metrics per batch
            self.client.log_batch(self.run_id, metrics=self._batch[i : i + 1000])
        self._batch = []

    def scalar(self, tag, value, step):
        if step != self._step:
            self._flush()
            self._step = step
        self._batch.append(self._metric(tag, value, int(time.time() * 1000), step))

    def video(self, tag, path, step, fps):
        self.client.log_artifact(self.run_id, str(path), artifact_path="videos")

    def hparams(self, params, metrics):
        self._flush()
        # at most 100 params per batch, values of at most 6000 characters; MLflow refuses to change a logged param,
        # so a resumed run (whose budget may have grown) logs only those not there yet
        logged = self.client.get_run(self.run_id).data.params
        items = [self._param(k, str(v)[:6000]) for k, v in params.items() if k not in logged]
        for i in range(0, len(items), 100):
            self.client.log_batch(self.run_id, params=items[i : i + 100])
        now = int(time.time() * 1000)
        self.client.log_batch(self.run_id, metrics=[self._metric(k, v, now, 0) for k, v in metrics.items()])

    def close(self, metrics_file):
        self._flush()
        if metrics_file is not None:
            self.client.log_artifact(self.run_id, str(metrics_file))
        self.client.set_terminated(self.run_id)
