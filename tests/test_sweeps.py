"""Sweeps through the real entry point on other launchers and sweepers: Ray (a local instance) and Optuna.

Both need optional extras (``pip install -e ".[cluster,optuna]"``); without them these tests are skipped.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import need_extra

REPO = Path(__file__).resolve().parents[1]
# Tiny neural runs on Pusher (the env the shipped search space is for): a few seconds of training each.
TINY = [
    "experiment=sac_gym",
    "env=pusher",
    "algo.hidden=[16,16]",
    "algo.batch_size=16",
    "algo.frames=300",
    "algo.init_random_frames=100",
    "algo.eval_every=150",
    "algo.eval_episodes=1",
    "algo.log_every=100",
    "env.time_limit=50",
    "checkpoint.every=100",
    "collector.frames_per_batch=50",
    "progress=false",
]
# Trial folders by number: the overrides of a sweep over many keys make a folder name too long for the filesystem.
BY_NUMBER = "hydra.sweep.subdir=${hydra.job.num}"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "RAY_DEDUP_LOGS": "0"}


def train(*args, timeout=900):
    out = subprocess.run(
        [sys.executable, "train.py", *args], cwd=REPO, capture_output=True, text=True, timeout=timeout, env=ENV
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    return out


@pytest.mark.slow
def test_ray_local_sweep_runs_both_jobs(tmp_path):
    need_extra("hydra_plugins.hydra_ray_launcher")
    train("-m", "seed=0,1", *TINY, "hydra/launcher=ray_local", f"hydra.sweep.dir={tmp_path}", BY_NUMBER)
    metrics = {json.loads(p.read_text())["seed"]: json.loads(p.read_text()) for p in tmp_path.glob("*/metrics.json")}
    assert sorted(metrics) == [0, 1]
    for m in metrics.values():
        assert m["status"] == "completed" and m["frames"] == 300 and m["updates"] > 0
        assert m["modes"]["none"]["final_return"] is not None
    # two different seeds, two different first evaluations (the jobs did not share one run)
    assert metrics[0]["evals"][0]["return"] != metrics[1]["evals"][0]["return"]


@pytest.mark.slow
def test_ray_job_killed_mid_run_resumes_from_its_checkpoint(tmp_path):
    """A Ray job killed after its first checkpoint (the driver, the local Ray instance and the job with it), then
    relaunched through the Ray launcher with resume=<its run folder>, continues from that checkpoint."""
    need_extra("hydra_plugins.hydra_ray_launcher")
    slow = ["algo.frames=3000", "algo.utd_ratio=0.1", "algo.eval_every=1000", "checkpoint.every=200"]
    sweep = tmp_path / "sweep"
    log = open(tmp_path / "first.log", "w")
    proc = subprocess.Popen(
        [
            sys.executable,
            "train.py",
            "-m",
            "seed=0",
            *TINY,
            *slow,
            "hydra/launcher=ray_local",
            f"hydra.sweep.dir={sweep}",
            BY_NUMBER,
        ],
        cwd=REPO,
        env=ENV,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    run_dir = sweep / "0"
    try:
        t0 = time.monotonic()
        while not list((run_dir / "checkpoints").glob("ckpt_*.pt")):
            assert proc.poll() is None, (tmp_path / "first.log").read_text()[-3000:]
            assert time.monotonic() - t0 < 600, "no checkpoint within 10 minutes"
            time.sleep(0.5)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the whole session: driver, Ray's own processes, the job
        proc.wait()
    assert not (run_dir / "metrics.json").exists()  # killed mid-run: no summary was written
    killed_at = max(int(p.name[len("ckpt_") : -len(".pt")]) for p in (run_dir / "checkpoints").glob("ckpt_*.pt"))
    assert 0 < killed_at < 3000
    train(
        "-m",
        "seed=0",
        *TINY,
        *slow,
        "hydra/launcher=ray_local",
        f"resume={run_dir}",
        f"hydra.sweep.dir={tmp_path / 'again'}",
        BY_NUMBER,
    )
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "completed" and metrics["frames"] == 3000
    assert metrics["resumed_from"] >= killed_at
    assert metrics["evals"][0]["frames"] == 0  # the history from before the kill came back with the checkpoint


@pytest.mark.slow
def test_optuna_study_finds_best_params(tmp_path):
    need_extra("hydra_plugins.hydra_optuna_sweeper")
    # algo.batch_size is one of the searched keys: a command-line value would fix it (the sweeper searches only
    # what the command line leaves open)
    tiny = [o for o in TINY if not o.startswith("algo.batch_size=")]
    train(
        "-m",
        *tiny,
        "hydra/sweeper=sac_search",
        "hydra.sweeper.n_trials=3",
        "hydra.sweeper.n_jobs=1",
        "checkpoint.every=0",
        f"hydra.sweep.dir={tmp_path}",
        BY_NUMBER,
    )
    results = yaml.safe_load((tmp_path / "optimization_results.yaml").read_text())
    assert set(results["best_params"]) == {
        "algo.actor_lr",
        "algo.critic_lr",
        "algo.alpha",
        "algo.batch_size",
        "algo.tau",
        "algo.utd_ratio",
    }
    trials = sorted(tmp_path.glob("[0-9]*/metrics.json"))
    assert len(trials) == 3
    finals = [json.loads(p.read_text())["modes"]["none"]["final_return"] for p in trials]
    # the objective Hydra received is each run's final evaluation return, and the study kept the largest
    assert results["best_value"] == pytest.approx(max(finals))
    best = trials[finals.index(max(finals))].parent
    overrides = yaml.safe_load((best / ".hydra" / "overrides.yaml").read_text())
    assert f"algo.batch_size={results['best_params']['algo.batch_size']}" in overrides
    assert 0.01 <= results["best_params"]["algo.alpha"] <= 0.5
