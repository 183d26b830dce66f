"""Run-folder ownership: one run per folder, a lock while it runs, atomic result files, failure marks, stop signals.

The contract (ARCHITECTURE.md, "Run folders"):

* A fresh run (no ``resume=``) into a folder that already holds a run (:func:`run_files`) is refused; with
  ``overwrite=true`` the old run is moved aside to ``<folder>.old-<k>`` first (:func:`move_aside`).
* While a run works, ``<run>/.lock`` holds ``<pid> <host>`` (:class:`FolderLock`). A second run into the folder is
  refused naming that process; the lock of a process that no longer exists (a kill -9) is taken over with a warning.
* Every result file is written to ``.<name>.tmp-<pid>`` beside it and renamed into place (:func:`atomic_write`), so a
  crash, a kill or a full disk leaves the old file or the new one, never half of one. Temporary files of a killed
  write are removed when the next run takes the folder (:func:`clean_temporary_files`).
* The results every runner leaves, ``curves.csv`` (``mode,<x>,return`` rows) and ``metrics.json`` (the summary), are
  written by :func:`write_results` only: curves first, ``metrics.json`` last (a folder with a ``metrics.json`` holds a
  finished session), each atomically, every curve's mode summarised under ``metrics["modes"]``.
* A run that fails after start-up gets a ``FAILED`` file holding the error (:func:`mark_failed`); the next
  successful session of the run removes it.
* Hydra writes its config copy into a per-process staging folder ``.hydra-pending-*`` (conf/config.yaml
  ``hydra.output_subdir``); :func:`settle_hydra_files` moves it to ``.hydra/`` (fresh run) or ``.hydra/resume_<k>/``
  (a resumed session), so a refused second run never overwrites the config of the run that owns the folder; a
  Ctrl-C before that removes it (:func:`discard_own_staging`).
* SIGTERM and SIGINT (Ctrl-C) are stop requests (:func:`stop_signals`): the running stage saves what it has and the
  job ends; a second Ctrl-C ends the process at once (a second SIGTERM does not: Slurm repeats it).

Generic: imports nothing of blend_rl, so every layer may use it.
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import re
import shutil
import signal
import socket
import sys
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

log = logging.getLogger(__name__)

METRICS_FILE = "metrics.json"
CURVES_FILE = "curves.csv"
LOCK_FILE = ".lock"
FAILED_FILE = "FAILED"
LOG_FILE = "train.log"
HYDRA_DIR = ".hydra"
STAGING_PREFIX = ".hydra-pending-"
#: Files and folders whose presence means "a run lives here" (any experiment's results or checkpoints).
RUN_FILES = (
    METRICS_FILE,
    "policy.pt",
    "subpolicies.pt",
    "composite.pt",
    "trajectory.npz",
    CURVES_FILE,
    "checkpoints",
    "modes",
    "subpolicies",
)
#: Disk errors that get one line naming the path and the cause instead of a traceback.
DISK_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EFBIG}


class RunFolderError(ValueError):
    """The run folder cannot be used (held by another run, holds another run); the message says what to do."""


# ------------------------------------------------------------------------------------------------- the folder


def run_files(folder: str | Path) -> list[str]:
    """The names of :data:`RUN_FILES` present in ``folder`` (empty: no run lives there)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    out = []
    for name in RUN_FILES:
        p = folder / name
        if p.is_file() or (p.is_dir() and any(p.iterdir())):
            out.append(name)
    return out


def move_aside(folder: str | Path) -> Path:
    """Rename ``folder`` to the first free ``<folder>.old-<k>`` (k = 1, 2, ...); returns the new path."""
    folder = Path(folder)
    k = 1
    while folder.with_name(f"{folder.name}.old-{k}").exists():
        k += 1
    target = folder.with_name(f"{folder.name}.old-{k}")
    os.rename(folder, target)
    return target


def clean_temporary_files(folder: str | Path) -> list[Path]:
    """Remove ``.<name>.tmp-<pid>`` files (a killed :func:`atomic_write`) anywhere below ``folder``."""
    removed = []
    for p in Path(folder).rglob(".*.tmp-*"):
        if p.is_file():
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


def mark_failed(folder: str | Path, error: str) -> None:
    """Write ``<folder>/FAILED`` (the error, then how to find and remove such folders); best effort."""
    try:
        atomic_write_text(
            Path(folder) / FAILED_FILE,
            f"{error.rstrip()}\n\nThis run failed after it started; its files are incomplete. "
            f"`python -m blend_rl.report <folder>` skips it; list failed runs with "
            f"`find outputs multirun -name {FAILED_FILE}`.\n",
        )
    except OSError:  # a full or read-only disk: the error line on the console is all that can be done
        pass


def clear_failed(folder: str | Path) -> None:
    (Path(folder) / FAILED_FILE).unlink(missing_ok=True)


class FolderLock:
    """``<folder>/.lock`` with ``<pid> <host>`` while this process works in ``folder``.

    Raises:
        RunFolderError: the folder is held by a live process (of this host), or by a process of another host.
    """

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_FILE
        self.held = False

    def acquire(self) -> FolderLock:
        self.folder.mkdir(parents=True, exist_ok=True)
        me = f"{os.getpid()} {socket.gethostname()}\n"
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid, host = read_lock(self.path)
                if pid == os.getpid() and host == socket.gethostname():
                    self.held = False  # held by this very process (a nested call): the outer owner releases it
                    return self
                if host not in (None, socket.gethostname()):
                    raise RunFolderError(
                        f"{self.folder} is in use by process {pid} on host {host} (lock file {self.path}); wait "
                        f"for that run to finish, or choose another folder (hydra.run.dir=...). If that process is "
                        f"gone, delete {self.path}."
                    ) from None
                if pid is not None and _alive(pid):
                    raise RunFolderError(
                        f"{self.folder} is in use by the run in process {pid} (lock file {self.path}); wait for it "
                        f"to finish, stop it (kill -TERM {pid} checkpoints and ends it), or choose another folder "
                        f"(hydra.run.dir=...)"
                    ) from None
                warnings.warn(
                    f"{self.path}: taking over the stale lock of process {pid}, which no longer runs (killed?)",
                    stacklevel=2,
                )
                self.path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w") as f:
                f.write(me)
            self.held = True
            return self
        raise RunFolderError(f"{self.path}: could not take the lock (another run keeps taking it)")

    def release(self) -> None:
        if self.held:
            pid, _ = read_lock(self.path)
            if pid == os.getpid():
                self.path.unlink(missing_ok=True)
            self.held = False


def read_lock(path: Path) -> tuple[int | None, str | None]:
    try:
        parts = path.read_text().split()
        return int(parts[0]), (parts[1] if len(parts) > 1 else None)
    except (OSError, ValueError, IndexError):
        return None, None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# ---------------------------------------------------------------------------------------------- Hydra's files


def staged_hydra_dir(output_dir: str | Path) -> Path | None:
    """The ``.hydra-pending-*`` folder that Hydra wrote for this process into ``output_dir`` (None: none).

    Hydra's file log handler points into it, which tells this process's staging folder from another's."""
    output_dir = Path(output_dir)
    for h in logging.getLogger().handlers:
        name = getattr(h, "baseFilename", None)
        if (
            name
            and Path(name).parent.name.startswith(STAGING_PREFIX)
            and Path(name).parent.parent == output_dir.resolve()
        ):
            return Path(name).parent
    found = sorted(output_dir.glob(f"{STAGING_PREFIX}*"), key=lambda p: p.stat().st_mtime)
    return found[-1] if found else None


def _repoint_log(old: Path, new: Path) -> None:
    """Move the log file handler of ``old`` (Hydra's) to append to ``new`` instead."""
    for h in list(logging.getLogger().handlers):
        if isinstance(h, logging.FileHandler) and Path(h.baseFilename) == old.resolve():
            h.acquire()
            try:
                h.close()
                h.baseFilename = str(new.resolve())
                h.mode = "a"
                h.stream = h._open()
            finally:
                h.release()


def next_resume_dir(run_dir: str | Path) -> Path:
    """``<run>/.hydra/resume_<k>`` for the first free k >= 1."""
    base = Path(run_dir) / HYDRA_DIR
    k = 1
    while (base / f"resume_{k}").exists():
        k += 1
    return base / f"resume_{k}"


def settle_hydra_files(staged: Path | None, target: Path, log_target: Path) -> None:
    """Move Hydra's staged files into ``target`` (``.hydra`` or ``.hydra/resume_<k>``) and its log to ``log_target``.

    Files already in ``target`` are replaced (a fresh run into an emptied folder); the staging folder is removed.
    """
    target.mkdir(parents=True, exist_ok=True)
    log_target.parent.mkdir(parents=True, exist_ok=True)
    if staged is None or not staged.is_dir():
        return
    staged_log = staged / LOG_FILE
    for p in staged.iterdir():
        if p.name == LOG_FILE:
            continue
        shutil.move(p, target / p.name)  # not os.replace: a resumed run may live on another file system
    if staged_log.exists():
        if log_target.exists():  # append what Hydra logged so far to the log there
            with open(log_target, "a") as dst:
                dst.write(staged_log.read_text())
            staged_log.unlink()
        else:
            shutil.move(staged_log, log_target)
    _repoint_log(staged_log, log_target)
    shutil.rmtree(staged, ignore_errors=True)


def remove_if_only_hydra(folder: Path) -> None:
    """Remove ``folder`` if it holds nothing but Hydra's staging folders (a resumed or refused job's new folder)."""
    try:
        if folder.is_dir() and all(p.name.startswith(STAGING_PREFIX) for p in folder.iterdir()):
            shutil.rmtree(folder)
            parent = folder.parent
            for _ in range(3):  # outputs/<experiment>/<env>/ left empty
                if parent.is_dir() and not any(parent.iterdir()):
                    parent.rmdir()
                    parent = parent.parent
    except OSError:
        pass


def discard_own_staging() -> list[Path]:
    """Remove this process's ``.hydra-pending-*`` folder (the one its log file handler points into) and the run
    folder Hydra made for it if nothing else is there; returns the staging folders removed.

    For a Ctrl-C after Hydra's start-up and before :func:`settle_hydra_files` ran; once it has, the handler points
    at ``train.log`` and nothing is removed."""
    root, removed = logging.getLogger(), []
    for h in list(root.handlers):
        name = getattr(h, "baseFilename", None)
        if name and Path(name).parent.name.startswith(STAGING_PREFIX):
            staged = Path(name).parent
            root.removeHandler(h)
            h.close()
            shutil.rmtree(staged, ignore_errors=True)
            remove_if_only_hydra(staged.parent)
            removed.append(staged)
    return removed


# ---------------------------------------------------------------------------------------------- atomic writes


def _tmp_name(path: Path) -> Path:
    """``.<stem>.tmp-<pid><suffix>``: the suffix stays last, for writers that pick the format from it (savefig,
    ffmpeg, ``np.savez``)."""
    return path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")


@contextlib.contextmanager
def atomic_write(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it, rename it to ``path`` and fsync the folder (the
    rename itself durable), else remove it."""
    path = Path(path)
    tmp = _tmp_name(path)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        if exc.errno in DISK_ERRNOS and (not exc.filename or ".tmp-" in str(exc.filename)):  # name the file meant
            raise type(exc)(exc.errno, exc.strerror, str(path)) from exc
        raise
    finally:
        if tmp.exists():
            tmp.unlink()
    try:
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


def atomic_write_text(path: str | Path, text: str) -> Path:
    with atomic_write(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def atomic_write_json(path: str | Path, obj) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2) + "\n")


class _RecordingWriter:
    """A binary file whose ``write`` errors are kept: ``torch.save`` turns a failed write (a full disk) into a
    ``RuntimeError`` ("unexpected pos ..."), which :func:`torch_save` turns back into that ``OSError``."""

    def __init__(self, f):
        self._f, self.error = f, None

    def write(self, b):
        try:
            return self._f.write(b)
        except OSError as exc:
            self.error = exc
            raise

    def flush(self):
        return self._f.flush()


def torch_save(obj, path: str | Path) -> None:
    """``torch.save(obj, path)``; a write that fails (full or read-only disk) raises its ``OSError`` naming ``path``."""
    import torch

    with open(path, "wb") as f:
        w = _RecordingWriter(f)
        try:
            torch.save(obj, w)
        except RuntimeError as exc:
            if w.error is None:
                raise
            e = w.error
            raise type(e)(e.errno, e.strerror, str(path)) from exc
        f.flush()
        os.fsync(f.fileno())


def atomic_torch_save(obj, path: str | Path) -> Path:
    with atomic_write(path) as tmp:
        torch_save(obj, tmp)
    return Path(path)


# ----------------------------------------------------------------------------------------- the results contract


def write_results(
    run_dir: str | Path,
    metrics: dict,
    curves: dict[str, list[tuple[int, float]]] | None = None,
    *,
    x_name: str = "frame",
) -> dict:
    """Write a run's results (ARCHITECTURE.md, "Run folder"): the one writer of ``curves.csv`` and ``metrics.json``.

    Args:
        run_dir: the run folder.
        metrics: the summary, written to ``metrics.json`` (indented JSON) last, so that a folder with a
            ``metrics.json`` holds a finished session.
        curves: ``{mode: [(x, return), ...]}`` in the order to write, or None (no ``curves.csv``: a runner without
            learning curves, e.g. trajectory optimisation). Every mode must have its entry in ``metrics["modes"]``.
        x_name: the x column's name: ``frame`` (neural runs), ``step`` or ``iteration`` (tabular runs).

    ``curves.csv`` is ``mode,<x_name>,return`` then one row per point (``x`` an int, the return a float). Both files are
    written atomically (:func:`atomic_write`). Returns ``metrics``.
    """
    run_dir = Path(run_dir)
    if not isinstance(metrics, dict):
        raise TypeError(f"metrics must be a dict, got {type(metrics).__name__}")
    if curves is not None:
        summarised = metrics.get("modes")
        missing = [m for m in curves if not isinstance(summarised, dict) or m not in summarised]
        if missing:
            raise ValueError(f"curves of modes {missing} have no entry in metrics['modes'] (the summary of each curve)")
        import csv

        with atomic_write(run_dir / CURVES_FILE) as tmp, open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["mode", x_name, "return"])
            for mode, points in curves.items():
                w.writerows([mode, int(x), float(y)] for x, y in points)
    atomic_write_json(run_dir / METRICS_FILE, metrics)
    return metrics


def disk_error_line(exc: BaseException) -> str | None:
    """``cannot write <path>: <OS cause>`` for a full / read-only / forbidden disk, else None."""
    for e in (exc, exc.__cause__, exc.__context__):
        if isinstance(e, OSError) and e.errno in DISK_ERRNOS:
            where = e.filename or "the run folder"
            name = Path(str(where)).name
            if ".tmp-" in name and name.startswith("."):  # name the file meant, not its temporary
                where = str(Path(str(where)).with_name(re.sub(r"\.tmp-\d+", "", name[1:])))
            return f"cannot write {where}: {e.strerror or os.strerror(e.errno)}"
    return None


# ------------------------------------------------------------------------------------------------------ stops


class _Stop:
    signum: int | None = None  # the first stop signal that came
    scoped: bool = False  # inside stop_signals() (a run of blend_rl.run); else each loop clears its own request


STOP = _Stop()


def note_stop(signum: int) -> None:
    """Record a stop request. A Ctrl-C after a first request ends the process at once (exit 130); a repeated
    SIGTERM does not: Slurm sends SIGTERM again while a preempted job is still saving (GraceTime 0), and the
    SIGKILL that follows after KillWait ends a job that takes too long anyway."""
    if STOP.signum is not None:
        if signum != signal.SIGINT:
            try:
                sys.stderr.write(f"\n{signal.Signals(signum).name} again: still stopping (saving what was done)\n")
                sys.stderr.flush()
            except (OSError, ValueError):
                pass
            return
        try:
            sys.stderr.write("\nCtrl-C again: exiting at once (the last checkpoint stays)\n")
            sys.stderr.flush()
        finally:
            os._exit(130)
    STOP.signum = signum


def stop_requested() -> bool:
    return STOP.signum is not None


@contextlib.contextmanager
def stop_signals() -> Iterator[_Stop]:
    """While active, SIGTERM and SIGINT only record a stop request (:data:`STOP`); restored afterwards."""
    STOP.signum, STOP.scoped = None, True
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGTERM, signal.SIGINT):
            previous[s] = signal.signal(s, lambda signum, frame: note_stop(signum))
    try:
        yield STOP
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        STOP.scoped = False


def end_unscoped_stop() -> None:
    """Forget a stop request that no :func:`stop_signals` scope owns (a training loop called on its own)."""
    if not STOP.scoped:
        STOP.signum = None
