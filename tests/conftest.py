"""Shared fixtures: exact Taxi models are cheap (~0.1 s) but used everywhere, so build each once per session."""

import os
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
