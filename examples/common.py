"""Shared by the examples: tiny Pusher sub-policies to blend, trained with blend_rl's own command line.

A real study trains each sub-policy for ~100 k frames (README, "Neural sub-policies"); the examples train for a few
hundred so that they finish in about a minute and show the plumbing, not the learning.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TINY = [
    "algo.frames=300",
    "algo.init_random_frames=100",
    "algo.eval_every=300",
    "algo.eval_episodes=1",
    "algo.hidden=[32,32]",
    "algo.batch_size=32",
    "collector.frames_per_batch=50",
    "progress=false",
]


def subpolicy_runs(root: Path, names=("reach", "push")) -> list[Path]:
    """Run folders of Pusher-v5 sub-policies trained on ``env.subreward=<name>``; trains the missing ones."""
    runs = []
    for name in names:
        run = root / name
        if not (run / "policy.pt").is_file():
            cmd = [
                sys.executable,
                str(REPO / "train.py"),
                "experiment=sac_gym",
                "env=pusher",
                f"env.subreward={name}",
                *TINY,
                f"hydra.run.dir={run}",
            ]
            print("+", " ".join(cmd[1:]), flush=True)
            subprocess.run(cmd, check=True, cwd=REPO)
        runs.append(run)
    return runs
