"""Repository paths: where a relative data path (``data/drum/skills.pt``) is looked up when the working directory
does not hold it. Imports nothing heavy (``train.py --help`` and config validation use it)."""

from __future__ import annotations

import os
from pathlib import Path

#: The repository root (the folder holding ``blend_rl/``, ``conf/`` and ``data/``).
REPO = Path(__file__).resolve().parents[1]


def resolve_path(path: str | os.PathLike[str]) -> Path:
    """``path`` as given if it exists (relative to the working directory), else relative to the repository."""
    p = Path(path).expanduser()
    if p.is_absolute() or p.exists():
        return p
    alt = REPO / p
    return alt if alt.exists() else p
