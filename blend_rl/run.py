"""Entry point behind ``train.py``: validate the config, set up the run, dispatch to the experiment."""

from __future__ import annotations

import logging
from pathlib import Path

import torch
from omegaconf import DictConfig

log = logging.getLogger(__name__)


class BlendError(Exception):
    """A problem with the user's input (config, files) that has a clear fix; printed without a traceback."""


def _experiments():
    # Imported lazily so that `train.py --help` and config errors stay fast.
    from blend_rl.experiments import neural, neural_blend
    from blend_rl.experiments.drum_trajopt import run_drum_trajopt
    from blend_rl.experiments.drum_trajopt import summary_table as drum_summary_table
    from blend_rl.experiments.taxi_blend import run_taxi_blend, summary_table

    return {"taxi_blend": (run_taxi_blend, summary_table), "neural": (neural.run_neural, neural.summary_table),
            "neural_blend": (neural_blend.run_neural_blend, neural_blend.summary_table),
            "drum_trajopt": (run_drum_trajopt, drum_summary_table)}


def run_dir_from_hydra() -> Path:
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def run(cfg: DictConfig, run_dir: str | Path | None = None) -> dict:
    """Run the experiment ``cfg.experiment_name`` into ``run_dir`` (default: Hydra's run folder).

    Returns the experiment's metrics (also written to ``run_dir/metrics.json``).
    """
    experiments = _experiments()
    if cfg.experiment_name not in experiments:
        raise BlendError(f"unknown experiment_name {cfg.experiment_name!r}; valid: {sorted(experiments)}")
    if cfg.threads < 1:
        raise BlendError(f"threads must be >= 1 (got {cfg.threads})")
    from blend_rl.device import resolve_device

    try:
        device = resolve_device(cfg.get("device"))
    except ValueError as exc:
        raise BlendError(str(exc)) from exc
    if "device" in cfg:
        cfg.device = str(device)  # device=auto resolved once: everything after this sees cpu or cuda
    algo = cfg.get("algo")
    if algo is not None and algo.get("cudagraphs", False) and device.type != "cuda":
        raise BlendError(f"algo.cudagraphs=true captures the update's GPU kernels: it needs device=cuda (or "
                         f"device=auto on a machine with a GPU); this run's device is {device}")
    torch.set_num_threads(int(cfg.threads))
    torch.manual_seed(int(cfg.seed))
    run_dir = Path(run_dir) if run_dir is not None else run_dir_from_hydra()
    runner, table = experiments[cfg.experiment_name]
    try:
        metrics = runner(cfg, run_dir)
    except ValueError as exc:  # input validation errors from the library carry their fix in the message
        raise BlendError(str(exc)) from exc
    print(f"\nrun folder: {run_dir.resolve()}")
    print(table(metrics))
    return metrics
