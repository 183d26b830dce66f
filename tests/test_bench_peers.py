"""Benchmarks check their optional peers (bench/_peers.py) before any work, in one line naming the extra."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))

from _peers import PEERS, missing_peers, peer_message  # noqa: E402


def test_missing_peer_names_the_extra_in_one_line():
    assert missing_peers(["json", "no_such_peer_module_xyz"]) == ["no_such_peer_module_xyz"]
    line = peer_message("bench/sac_throughput.py", ["stable_baselines3"], skip_flag="--no-sb3")
    assert line == (
        "error: bench/sac_throughput.py compares against stable-baselines3, which is not installed: "
        'pip install -e ".[bench]", or pass --no-sb3 to leave the comparison out'
    )
    assert "\n" not in line


def test_the_bench_extra_pins_every_peer():
    text = (REPO / "pyproject.toml").read_text()
    bench = text.split("bench = [", 1)[1].split("]", 1)[0]
    for dist, extra in PEERS.values():
        assert extra == "bench" and f'"{dist}==' in bench


@pytest.mark.slow
def test_require_peers_exits_before_work():
    code = (
        "import sys; sys.path.insert(0, 'bench')\n"
        "from _peers import require_peers\n"
        "require_peers('bench/x.py', ['stable_baselines3', 'no_such_peer_module_xyz'])\n"
        "print('work started')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "work started" not in out.stdout
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "no_such_peer_module_xyz" in lines[0] and 'pip install -e ".[bench]"' in lines[0]
