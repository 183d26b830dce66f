"""Same seed on CPU, same config: bitwise identical losses for the first 1000 updates (SAC), and for soft-Q too."""

from pathlib import Path

import pytest
import torch
from conftest import compose_config

from blend_rl.run import run
from blend_rl.schema import register_configs

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
register_configs()
# init 100 + (1080 - 100) frames, updates from the batch that completes the random frames: exactly 1000 updates.
BASE = [
    "experiment=sac_gym",
    "algo.hidden=[16,16]",
    "algo.batch_size=16",
    "algo.init_random_frames=100",
    "algo.eval_every=100000",
    "algo.eval_episodes=1",
    "algo.log_every=500",
    "env.time_limit=50",
    "checkpoint.every=0",
    "collector.frames_per_batch=20",
    "progress=false",
    "logger.backends=[]",
]


def make_cfg(overrides):
    return compose_config(overrides)


def losses_of(overrides, run_dir, monkeypatch) -> torch.Tensor:
    """Run in-process and return every update's loss outputs, ``(updates, n_outputs)``."""
    import blend_rl.neural.loop as loop

    real_update, rows = loop.update, []

    def recording(algo, batch, **kwargs):
        out = real_update(algo, batch, **kwargs)
        rows.append(torch.stack([out.get(k).reshape(()) for k in sorted(out.keys())]))
        return out

    monkeypatch.setattr(loop, "update", recording)
    run(make_cfg(BASE + overrides), run_dir=run_dir)
    monkeypatch.undo()
    return torch.stack(rows)


@pytest.mark.slow
def test_sac_same_seed_gives_identical_losses_for_1000_updates(tmp_path, monkeypatch):
    first = losses_of(["algo.frames=1080", "seed=3"], tmp_path / "a", monkeypatch)
    second = losses_of(["algo.frames=1080", "seed=3"], tmp_path / "b", monkeypatch)
    assert first.shape == (1000, 5)  # alpha, entropy, loss_actor, loss_alpha, loss_qvalue
    assert torch.isfinite(first).all()
    assert torch.equal(first, second)  # bitwise
    other = losses_of(["algo.frames=200", "seed=4"], tmp_path / "c", monkeypatch)
    assert not torch.equal(first[: len(other)], other)


def test_soft_q_same_seed_gives_identical_losses(tmp_path, monkeypatch):
    taxi = ["algo=soft_q", "env=taxi_onehot", "env.time_limit=30", "algo.frames=400", "seed=1"]
    first = losses_of(taxi, tmp_path / "a", monkeypatch)
    second = losses_of(taxi, tmp_path / "b", monkeypatch)
    assert len(first) == pytest.approx(80, abs=1)  # utd 0.25 on 320 frames
    assert torch.equal(first, second)
