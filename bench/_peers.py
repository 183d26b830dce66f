"""Optional peers of the benchmarks (not dependencies of blend_rl): check them before any work is done.

    from _peers import require_peers       # bench/ is on sys.path when a benchmark runs as a script
    require_peers("bench/sac_throughput.py", ["stable_baselines3"], skip_flag="--no-sb3")

A missing peer ends the benchmark at once with one line naming the peer and the extra that installs it
(``pip install -e ".[bench]"``, pinned in pyproject.toml), and exit status 2. ``importlib.util.find_spec`` looks the
module up without importing it, so the check costs nothing when the peer is there.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Sequence

#: module -> (distribution name, pyproject extra that pins it)
PEERS = {"stable_baselines3": ("stable-baselines3", "bench")}


def missing_peers(modules: Sequence[str]) -> list[str]:
    """The modules of ``modules`` that cannot be imported here."""
    return [m for m in modules if importlib.util.find_spec(m) is None]


def peer_message(script: str, missing: Sequence[str], skip_flag: str | None = None) -> str:
    """The one line a benchmark prints when ``missing`` peers are not installed."""
    names = ", ".join(PEERS.get(m, (m, "bench"))[0] for m in missing)
    extras = sorted({PEERS.get(m, (m, "bench"))[1] for m in missing})
    install = " ".join(f'pip install -e ".[{e}]"' for e in extras)
    skip = f", or pass {skip_flag} to leave the comparison out" if skip_flag else ""
    return f"error: {script} compares against {names}, which is not installed: {install}{skip}"


def require_peers(script: str, modules: Sequence[str], skip_flag: str | None = None) -> None:
    """Exit with :func:`peer_message` (status 2) unless every module of ``modules`` can be imported."""
    missing = missing_peers(modules)
    if missing:
        print(peer_message(script, missing, skip_flag), file=sys.stderr)
        raise SystemExit(2)
