"""A Hydra callback that checks, before Hydra makes the run folder, that it can be made and written.

Hydra creates ``hydra.run.dir`` (``hydra.sweep.dir`` for ``-m``) and writes its config copy there before
``train.py``'s task function runs, so a read-only or full disk would end in Hydra's traceback. This callback
(``hydra.callbacks.folder_check`` in conf/config.yaml) runs first and ends the job with one line naming the folder
and the cause (exit 2), leaving nothing behind. Light on purpose: imports nothing heavy (``train.py`` start-up).
"""

from __future__ import annotations

import errno
import os
import sys
import tempfile
from pathlib import Path

from hydra.experimental.callback import Callback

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
        fix = "free some space, or choose another folder" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else \
            "choose another folder"
        return f"cannot write {folder}: {exc.strerror or os.strerror(exc.errno or errno.EIO)} ({fix}: {key}=...)"
    return None


class FolderCheck(Callback):
    """Refuses (exit 2, one line) a run or sweep whose output folder cannot be made or written."""

    def _check(self, folder, key: str) -> None:
        problem = writable_problem(str(folder), key)
        if problem is not None:
            print(f"error: {problem}", file=sys.stderr)
            sys.exit(2)

    def on_run_start(self, config, **kwargs) -> None:
        self._check(config.hydra.run.dir, "hydra.run.dir")

    def on_multirun_start(self, config, **kwargs) -> None:
        self._check(config.hydra.sweep.dir, "hydra.sweep.dir")
