"""Hydra callbacks of the entry points (``conf/config.yaml``: ``hydra.callbacks``), both before Hydra makes the run
folder: :class:`ValidateCallback` (``validate``) runs :func:`blend_rl.validate.validate_config`; :class:`FolderCheck`
(``folder_check``) refuses a read-only or full output folder in one line (Hydra creates ``hydra.run.dir`` /
``hydra.sweep.dir`` and writes its config copy there before the task function runs, so that would otherwise end
in Hydra's traceback), leaving nothing behind.

It sits above both :mod:`blend_rl.validate` (the checks) and :mod:`blend_rl.cli` (the wording of a composition
error), which import nothing of it. Nothing here imports torch.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from blend_rl.cli import composition_message, refuse
from blend_rl.errors import BlendError
from blend_rl.validate import validate_config

__all__ = ["FolderCheck", "ValidateCallback", "writable_problem"]


class ValidateCallback(Callback):
    """Hydra callback (``conf/config.yaml``: ``hydra.callbacks.validate``): validate before the run folder exists.

    Hydra turns an exception raised by a callback into a warning and goes on, so a refused config exits here
    (``SystemExit`` is not an ``Exception``: it passes Hydra's handler). A multirun with the basic sweeper checks
    every job's config (up to :attr:`MAX_SWEEP_JOBS`; beyond, each job is checked by ``run()`` as it starts) before
    the sweep folder exists.
    """

    MAX_SWEEP_JOBS = 64

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._check(config)

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._check(config)
        jobs = _sweep_jobs(config)
        if not jobs or len(jobs) > self.MAX_SWEEP_JOBS:
            return
        from hydra.core.global_hydra import GlobalHydra

        loader = GlobalHydra.instance().config_loader()
        for i, job in enumerate(jobs):
            try:
                job_cfg = loader.load_sweep_config(config, list(job))
            except Exception as exc:  # noqa: BLE001 - a value Hydra cannot compose: worded as train.py words it
                refuse(
                    f"job #{i} of the sweep ({' '.join(job)}): "
                    f"{composition_message(exc, list(job), str(config.hydra.job.config_name))}"
                )
            try:
                validate_config(job_cfg)
            except BlendError as exc:
                refuse(f"job #{i} of the sweep ({' '.join(job)}): {exc}")

    @staticmethod
    def _check(config: DictConfig) -> None:
        try:
            validate_config(config)
        except BlendError as exc:
            refuse(str(exc))


def _sweep_jobs(config: DictConfig) -> list[list[str]] | None:
    """The override list of every job of a basic-sweeper multirun (None for another sweeper, e.g. Optuna)."""
    target = OmegaConf.select(config, "hydra.sweeper._target_")
    if target != "hydra._internal.core_plugins.basic_sweeper.BasicSweeper":
        return None
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    params = config.hydra.sweeper.get("params")
    params = (OmegaConf.to_container(params, resolve=False) if OmegaConf.is_config(params) else params) or {}
    arguments = [f"{k}={v}" for k, v in params.items()] + list(config.hydra.overrides.task)
    try:
        parser = OverridesParser.create(config_loader=GlobalHydra.instance().config_loader())
        batches = BasicSweeper.split_arguments(parser.parse_overrides(arguments), None)
    except Exception:  # noqa: BLE001 - the sweeper reports its own syntax errors
        return None
    return [list(job) for batch in batches for job in batch]


#: What the probe writes: enough for Hydra's config copies (config.yaml, hydra.yaml, overrides.yaml).
PROBE_BYTES = 16 * 1024


def writable_problem(folder: str | Path, key: str = "hydra.run.dir") -> str | None:
    """``cannot write <folder>: <cause>`` when ``folder`` cannot be created and written; None when it can.

    Creates nothing: probes the nearest existing ancestor (where ``folder`` would be made) with a temporary file."""
    folder = Path(folder).absolute()
    base = folder
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        return f"cannot write {folder}: {base} is not a folder (choose another folder: {key}=...)"
    try:
        with tempfile.TemporaryFile(dir=base) as f:
            f.write(b"\0" * PROBE_BYTES)
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        fix = (
            "free some space, or choose another folder"
            if exc.errno in (errno.ENOSPC, errno.EDQUOT)
            else "choose another folder"
        )
        return f"cannot write {folder}: {exc.strerror or os.strerror(exc.errno or errno.EIO)} ({fix}: {key}=...)"
    return None


class FolderCheck(Callback):
    """Refuses (exit 2, one line) a run or sweep whose output folder cannot be made or written."""

    def _check(self, folder, key: str) -> None:
        problem = writable_problem(str(folder), key)
        if problem is not None:
            refuse(problem)

    def on_run_start(self, config, **kwargs) -> None:
        self._check(config.hydra.run.dir, "hydra.run.dir")

    def on_multirun_start(self, config, **kwargs) -> None:
        self._check(config.hydra.sweep.dir, "hydra.sweep.dir")
