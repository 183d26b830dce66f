"""The files of a neural run folder that both training checkpoints and the saved policy deal with.

Atomic ``torch.save`` writes, ``weights_only`` reads, the checkpoint folder's listing (a policy folder without
``policy.pt`` but with checkpoints is an unfinished run), signature differences and the command-line overrides that
started a run (for the "resume it with ..." hints). :mod:`blend_rl.neural.checkpoint` (training checkpoints) and
:mod:`blend_rl.neural.saved_policy` (``policy.pt``) both build on it, so neither imports the other's internals.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import torch

from blend_rl.run_folder import atomic_torch_save

CHECKPOINT_DIR = "checkpoints"
PRODUCE_HINT = "python train.py experiment=sac_gym"
_NAME = re.compile(r"^ckpt_(\d{12})\.pt$")


# ----------------------------------------------------------------------------------------------------------- file I/O


#: ``torch.save`` to a temporary file beside ``path``, fsync, ``os.replace`` (atomic on POSIX), fsync the folder;
#: versioned files (checkpoints, ``policy.pt``) go through :class:`blend_rl.versioned.FileFormat`, which uses it.
atomic_save = atomic_torch_save


def load_file(path: Path) -> Any:
    """A ``torch.save`` file read on the CPU with ``weights_only=True`` (never unpickles code)."""
    return torch.load(path, map_location="cpu", weights_only=True)


# ------------------------------------------------------------------------------------------------------------ listing


def checkpoint_dir(run_dir: str | Path) -> Path:
    return Path(run_dir) / CHECKPOINT_DIR


def list_checkpoints(run_dir: str | Path) -> list[Path]:
    """Checkpoint files of a run, oldest first (by frame count in the name)."""
    folder = checkpoint_dir(run_dir)
    if not folder.is_dir():
        return []
    return sorted((p for p in folder.iterdir() if _NAME.match(p.name)), key=checkpoint_frames)


def checkpoint_frames(path: Path) -> int:
    """The frame count in a checkpoint's file name."""
    return int(_NAME.match(Path(path).name)[1])


# -------------------------------------------------------------------------------------------------------- differences


def differences(saved: Any, current: Any, prefix: str = "") -> list[str]:
    if isinstance(saved, dict) and isinstance(current, dict):
        out = []
        for key in list(saved) + [k for k in current if k not in saved]:
            out += differences(saved.get(key), current.get(key), f"{prefix}{key}.")
        return out
    return [] if saved == current else [f"{prefix[:-1]}: {saved!r} there, {current!r} here"]


def original_overrides(run_dir: Path) -> str:
    """The command-line overrides that started ``run_dir`` (from Hydra's overrides.yaml), ending in a space."""
    path = run_dir / ".hydra" / "overrides.yaml"
    try:
        from blend_rl.config import load_saved_config

        overrides = [o for o in load_saved_config(path) if not str(o).startswith(("resume=", "hydra."))]
    except Exception:
        return "experiment=sac_gym <its env=/algo= options> "
    return "".join(f"{o} " for o in overrides) or "experiment=sac_gym "
