"""Shared fixtures: exact Taxi models are cheap (~0.1 s) but used everywhere, so build each once per session."""

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

# Tests must behave the same on a 2-core CI box with other load: one thread, no progress bars.
os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def taxi_model():
    from blend_rl.envs.taxi import build_taxi_model

    return build_taxi_model(rainy_probability=1.0)


@pytest.fixture(scope="session")
def noisy_taxi_model():
    from blend_rl.envs.taxi import build_taxi_model

    return build_taxi_model(rainy_probability=0.9)


@pytest.fixture(scope="session")
def thesis_split():
    return {"walls": {"wall": 1.0}, "task": {"move": 1.0, "dropoff": 1.0, "illegal": 1.0}}


def compose_config(overrides=()):
    """Compose the project's Hydra config in-process, as ``python train.py <overrides>`` would."""
    from hydra import compose, initialize_config_dir

    from blend_rl.schema import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


# Tiny SAC runs shared by the neural test files. In-process: 300 frames on Pusher, a checkpoint and an evaluation
# every 100 frames (a few seconds).
TINY_SAC = [
    "experiment=sac_gym",
    "algo.hidden=[16,16]",
    "algo.batch_size=16",
    "algo.frames=300",
    "algo.init_random_frames=100",
    "algo.eval_every=100",
    "algo.eval_episodes=1",
    "algo.log_every=100",
    "env.time_limit=50",
    "checkpoint.every=100",
    "collector.frames_per_batch=20",
    "progress=false",
]
# Subprocess runs (signals, locks, files): mostly collection (utd 0.1), a checkpoint every 200 frames.
SUB_SAC = [
    "experiment=sac_gym",
    "algo.hidden=[16,16]",
    "algo.batch_size=16",
    "algo.init_random_frames=100",
    "algo.utd_ratio=0.1",
    "algo.eval_every=1000",
    "algo.eval_episodes=1",
    "algo.log_every=500",
    "env.time_limit=50",
    "checkpoint.every=200",
    "collector.frames_per_batch=20",
    "progress=false",
]


def cli(script, *args, cwd=REPO):
    """Run one of the repository's scripts (``train.py``, ``evaluate.py``, ``bench/...``) in a subprocess."""
    return subprocess.run(
        [sys.executable, str(REPO / script), *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )


# Drum runs shared by the drum test files (test_drum_policy_run.py, test_drum_blend.py): a few hundred frames,
# enough to exercise every part (updates, evaluation, video, policy.pt), not to learn.
TINY_DRUM = [
    "algo.frames=300",
    "algo.init_random_frames=100",
    "algo.eval_every=300",
    "algo.eval_episodes=1",
    "algo.batch_size=32",
    "algo.pretrain_updates=20",
    "algo.demo_limit=8",
    "env.random_duration_s=2.0",
    "progress=false",
]
DRUM_DEMOS = REPO / "data" / "drum" / "planner_demos.npz"


def frozen_policy(algo, sig, q_nets, actor=None, alpha=0.2, gamma=0.99):
    """A :class:`~blend_rl.neural.checkpoint.LoadedPolicy` from networks made in a test (frozen, on the CPU), as
    ``load_policy`` rebuilds one from a ``policy.pt``; ``algo`` ``sac`` (``actor`` set) or ``soft_q``."""
    import torch

    from blend_rl.neural.checkpoint import LoadedPolicy

    return LoadedPolicy(
        algo=algo,
        alpha=alpha,
        gamma=gamma,
        signature=sig,
        env={},
        subreward=None,
        frames=0,
        path=Path("."),
        device=torch.device("cpu"),
        actor=actor,
        q_nets=torch.nn.ModuleList(q_nets).eval().requires_grad_(False),
    )


# Tiny one-hot Taxi budget of the neural blend / GPI tests (120 frames, an evaluation every 60); prepend the
# experiment (and algo / env) it runs.
TINY_TAXI_BUDGET = [
    "algo.hidden=[16]",
    "algo.batch_size=16",
    "algo.frames=120",
    "algo.init_random_frames=40",
    "algo.eval_every=60",
    "algo.eval_episodes=1",
    "algo.log_every=40",
    "env.time_limit=30",
    "checkpoint.every=60",
    "collector.frames_per_batch=20",
    "progress=false",
]
# Tiny Pusher SAC runs of the shaping tests (sub-policies and blends): 160 frames, an evaluation every 80.
TINY_PUSHER = [
    "experiment=sac_gym",
    "env=pusher",
    "algo.hidden=[16,16]",
    "algo.batch_size=16",
    "algo.frames=160",
    "algo.init_random_frames=80",
    "algo.eval_every=80",
    "algo.eval_episodes=1",
    "algo.log_every=40",
    "env.time_limit=40",
    "checkpoint.every=80",
    "collector.frames_per_batch=20",
    "progress=false",
]


def need_extra(module: str):
    """``pytest.importorskip(module)`` for a test of an optional extra; with ``BLEND_RL_REQUIRE_EXTRAS=1`` (CI's
    extras venv) a missing module is an error, so those tests cannot skip where they are meant to run."""
    if os.environ.get("BLEND_RL_REQUIRE_EXTRAS") == "1":
        return importlib.import_module(module)
    return pytest.importorskip(module)
