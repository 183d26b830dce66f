"""``device=auto|cpu|cuda``: one resolution at the start of a run, and the same code paths on CPU as on a GPU."""

import json

import pytest
import torch
from conftest import compose_config
from tensordict import TensorDict

from blend_rl.device import resolve_device
from blend_rl.run import BlendError, run
from blend_rl.schema import register_configs

torch.set_num_threads(1)
register_configs()
TINY = [
    "experiment=sac_gym",
    "env=pusher",
    "algo.hidden=[16,16]",
    "algo.batch_size=16",
    "algo.frames=150",
    "algo.init_random_frames=50",
    "algo.eval_every=100",
    "algo.eval_episodes=1",
    "algo.log_every=50",
    "env.time_limit=50",
    "checkpoint.every=0",
    "collector.frames_per_batch=25",
    "progress=false",
]
GPU = torch.cuda.is_available()


def test_auto_is_cuda_when_torch_sees_a_gpu_else_cpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    assert resolve_device(None) == torch.device("cpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == torch.device("cuda")
    assert resolve_device("AUTO") == torch.device("cuda")


def test_explicit_devices_are_checked():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")
    with pytest.raises(ValueError, match=r"device='gpu0' is not a device; choose auto, cpu, cuda or cuda:N"):
        resolve_device("gpu0")
    with pytest.raises(ValueError, match="only CPU and CUDA devices are supported"):
        resolve_device("meta")
    if not GPU:
        with pytest.raises(ValueError, match="torch sees no CUDA GPU.*use device=auto or device=cpu"):
            resolve_device("cuda")


def test_bad_device_is_one_clear_error_before_any_work(tmp_path):
    with pytest.raises(BlendError, match="device=tpu is not a device: choose cpu, cuda, cuda:N or auto"):
        run(compose_config(TINY + ["device=tpu"]), run_dir=tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_replay_storage_lives_on_the_learner_device():
    from blend_rl.neural.loop import make_replay_buffer

    device = resolve_device("auto")
    cfg = compose_config(TINY + ["device=auto"])
    rb = make_replay_buffer(cfg.algo, device=device)
    batch = TensorDict({"observation": torch.randn(25, 3), ("next", "reward"): torch.randn(25, 1)}, [25])
    rb.extend(batch)  # a collected (CPU) batch crosses once, here
    sample = rb.sample()
    assert sample.device == device and sample.get("observation").device.type == device.type
    assert sample.batch_size == torch.Size([16])


def test_device_auto_run_trains_everything_on_the_resolved_device(tmp_path):
    """SAC with a replay-side shaping transform on two frozen sub-policies: networks, losses, storage, sub-policies
    and the transform on ``auto``'s device, envs on the CPU. This box has no GPU: CPU here, the same code path."""
    subs = []
    for name in ("reach", "push"):
        run(compose_config(TINY + ["device=auto", f"env.subreward={name}"]), run_dir=tmp_path / name)
        subs.append(str(tmp_path / name))
    cfg = compose_config(
        TINY + ["device=auto", "shaping=value", "shaping.where=replay", f"shaping.subpolicies=[{','.join(subs)}]"]
    )
    metrics = run(cfg, run_dir=tmp_path / "shaped")
    assert cfg.device == str(resolve_device("auto"))  # resolved once, for everything after it
    assert metrics["status"] == "completed" and metrics["updates"] > 0
    assert all(torch.isfinite(torch.tensor(e["return"])) for e in metrics["evals"])
    saved = json.loads((tmp_path / "shaped" / "metrics.json").read_text())
    assert saved["modes"]["value"]["final_return"] == metrics["modes"]["value"]["final_return"]
