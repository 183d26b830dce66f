"""Checkpoints and resume: atomic writes, keep-k, RNG and buffer round trips, kill -9 then resume, SIGTERM,
corrupt or foreign checkpoints, runs of another algo/env, and a non-finite loss."""

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import SUB_SAC, TINY_SAC, compose_config
from tensordict import TensorDict

from blend_rl.neural.checkpoint import (
    Checkpointer,
    CheckpointError,
    atomic_save,
    capture_rng,
    list_checkpoints,
    load_buffer_file,
    load_latest_checkpoint,
    restore_rng,
)
from blend_rl.run import BlendError, run
from blend_rl.schema import register_configs

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
register_configs()
TINY = list(TINY_SAC)
# Subprocess runs: mostly collection (utd 0.1), a checkpoint every 200 frames, a few seconds in all.
SUB = list(SUB_SAC)


def make_cfg(overrides):
    return compose_config(overrides)


def frames_of(path: Path) -> int:
    return int(path.name[len("ckpt_") : -len(".pt")])


def start(run_dir: Path, *extra) -> subprocess.Popen:
    log = open(run_dir.parent / f"{run_dir.name}.log", "w")
    return subprocess.Popen(
        [sys.executable, "train.py", *SUB, f"hydra.run.dir={run_dir}", *extra],
        cwd=REPO,
        stdout=log,
        stderr=subprocess.STDOUT,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )


def wait_for_checkpoint(run_dir: Path, proc: subprocess.Popen, timeout: float = 120) -> Path:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        found = list_checkpoints(run_dir)
        if found:
            return found[-1]
        assert proc.poll() is None, (run_dir.parent / f"{run_dir.name}.log").read_text()[-3000:]
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("no checkpoint appeared")


# ---------------------------------------------------------------------------------------------------- units


def test_rng_states_round_trip():
    state = capture_rng()
    a = (torch.rand(3), np.random.rand(3), random.random())
    restore_rng(state)
    b = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_atomic_save_leaves_the_old_file_when_writing_fails(tmp_path, monkeypatch):
    path = atomic_save({"v": 1}, tmp_path / "x.pt")

    def broken_save(obj, f):
        f.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        atomic_save({"v": 2}, path)
    monkeypatch.undo()
    assert torch.load(path, weights_only=True) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["x.pt"]  # no temporary left behind


def small_state():
    from blend_rl.neural.loop import TrainingState, make_replay_buffer
    from blend_rl.neural.losses import make_algorithm

    cfg = make_cfg(TINY + ["algo.buffer_size=64", "algo.frames=64"])
    sig = {
        "observation_key": "observation",
        "observation_dim": 3,
        "action_kind": "continuous",
        "action_dim": 2,
        "action_low": [-1.0, -1.0],
        "action_high": [1.0, 1.0],
    }
    state = TrainingState(algo=make_algorithm(cfg.algo, sig), replay_buffer=make_replay_buffer(cfg.algo))
    return cfg, state


def test_checkpointer_keeps_the_newest_and_round_trips_the_buffer(tmp_path):
    cfg, state = small_state()
    ckpt = Checkpointer(tmp_path, cfg, {"sig": 1}, every=10, keep=2, save_buffer=True)
    for i in range(4):  # 4 x 30 transitions into a 64-slot buffer: it wraps around
        state.replay_buffer.extend(TensorDict({"observation": torch.randn(30, 3) + i}, [30]))
        state.frames += 30
        ckpt.save(state)
    names = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert names == [
        "ckpt_000000000090.buffer.pt",
        "ckpt_000000000090.pt",
        "ckpt_000000000120.buffer.pt",
        "ckpt_000000000120.pt",
    ]
    payload, path = load_latest_checkpoint(tmp_path, {"sig": 1})
    assert payload["frames"] == 120 and path.name == "ckpt_000000000120.pt"
    _, fresh = small_state()
    fresh.load_state_dict(payload["state"])
    fresh.load_buffer_state_dict(load_buffer_file(path, payload["buffer"]))
    assert len(fresh.replay_buffer) == 64 and fresh.replay_buffer.write_count == 120
    assert torch.equal(fresh.replay_buffer[:]["observation"], state.replay_buffer[:]["observation"])
    assert fresh.frames == 120
    for a, b in zip(fresh.algo.loss.state_dict().values(), state.algo.loss.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_a_full_buffer_restored_into_a_larger_one_writes_after_the_stored_part(tmp_path):
    # a resume with a longer budget grows the capacity (min(buffer_size, frames)): the saved cursor (0 after a
    # wrap) must not apply there, or sampling draws slots that were never written (NaN losses after the resume)
    from blend_rl.neural.loop import TrainingState, make_replay_buffer
    from blend_rl.neural.losses import make_algorithm

    cfg, state = small_state()
    for i in range(4):
        state.replay_buffer.extend(TensorDict({"observation": torch.randn(30, 3) + i}, [30]))
    assert state.replay_buffer.writer.state_dict()["_cursor"] != len(state.replay_buffer)  # wrapped
    saved = state.buffer_state_dict()
    big = make_cfg(TINY + ["algo.buffer_size=256", "algo.frames=256"])
    sig = {
        "observation_key": "observation",
        "observation_dim": 3,
        "action_kind": "continuous",
        "action_dim": 2,
        "action_low": [-1.0, -1.0],
        "action_high": [1.0, 1.0],
    }
    fresh = TrainingState(algo=make_algorithm(big.algo, sig), replay_buffer=make_replay_buffer(big.algo))
    fresh.load_buffer_state_dict(saved)
    new = torch.full((10, 3), 7.0)
    fresh.replay_buffer.extend(TensorDict({"observation": new}, [10]))
    stored = fresh.replay_buffer[:]["observation"]
    assert len(fresh.replay_buffer) == 74
    assert torch.equal(stored[:64], state.replay_buffer[:]["observation"]) and torch.equal(stored[64:], new)


class NotAllowed:
    """Loading this would mean unpickling code: weights_only refuses it."""


def test_loading_never_unpickles_code_and_falls_back(tmp_path):
    cfg, state = small_state()
    Checkpointer(tmp_path, cfg, {"sig": 1}, every=10, keep=5, save_buffer=False).save(state)
    torch.save(
        {"format": "blend_rl.neural_checkpoint.v1", "obj": NotAllowed()},
        tmp_path / "checkpoints" / "ckpt_000000009999.pt",
    )
    with pytest.warns(UserWarning, match="cannot read checkpoint .*ckpt_000000009999.pt"):
        payload, path = load_latest_checkpoint(tmp_path)
    assert path.name == "ckpt_000000000000.pt"


def test_missing_or_empty_resume_folder(tmp_path):
    with pytest.raises(CheckpointError, match="no such run folder.*python train.py experiment=sac_gym"):
        load_latest_checkpoint(tmp_path / "nope")
    with pytest.raises(CheckpointError, match="holds no checkpoints/ckpt_"):
        load_latest_checkpoint(tmp_path)


# ------------------------------------------------------------------------------------------- in-process runs


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("ckpt") / "run"
    run(make_cfg(TINY), run_dir=run_dir)
    return run_dir


@pytest.mark.slow
def test_corrupt_latest_checkpoint_resumes_from_the_previous_one(finished_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(finished_run, run_dir)
    latest = list_checkpoints(run_dir)[-1]
    assert frames_of(latest) == 300
    latest.write_bytes(latest.read_bytes()[:1000])  # truncated mid-write by a crash (or a full disk)
    with pytest.warns(UserWarning, match="cannot read checkpoint .*ckpt_000000000300.pt"):
        metrics = run(make_cfg(TINY + ["algo.frames=400", f"resume={run_dir}"]), run_dir=tmp_path / "new")
    assert metrics["resumed_from"] == 200 and metrics["frames"] == 400 and metrics["status"] == "completed"
    saved = json.loads((run_dir / "metrics.json").read_text())  # the run went on in its own folder
    assert saved["frames"] == 400 and [e["frames"] for e in saved["evals"]] == [0, 100, 200, 300, 400]
    assert not (tmp_path / "new" / "metrics.json").exists()


def test_a_run_of_another_env_or_algo_is_refused(finished_run, tmp_path):
    with pytest.raises(
        BlendError,
        match=r"does not fit this one \(it is algo=sac env=halfcheetah, this run is "
        r"algo=sac env=pusher.*Resume it with its own options: `python train.py "
        r"experiment=sac_gym",
    ):
        run(make_cfg(TINY + ["env=pusher", f"resume={finished_run}"]), run_dir=tmp_path)
    with pytest.raises(BlendError, match="this run is algo=soft_q env=taxi_onehot"):
        run(make_cfg(TINY + ["algo=soft_q", "env=taxi_onehot", f"resume={finished_run}"]), run_dir=tmp_path)
    with pytest.raises(BlendError, match=r"algo.alpha: 0.2 there, 0.5 here"):
        run(make_cfg(TINY + ["algo.alpha=0.5", f"resume={finished_run}"]), run_dir=tmp_path)


def test_non_finite_loss_stops_with_the_term_and_frame_and_keeps_the_last_checkpoint(tmp_path, monkeypatch):
    import blend_rl.neural.loop as loop

    real_update, calls = loop.update, []

    def poisoned(algo, batch, **kwargs):
        calls.append(1)
        if len(calls) > 130:  # in the batch of frame 220, after the checkpoint at frame 200
            batch.set(("next", "reward"), torch.full_like(batch.get(("next", "reward")), float("nan")))
        return real_update(algo, batch, **kwargs)

    monkeypatch.setattr(loop, "update", poisoned)
    with pytest.raises(BlendError, match=r"non-finite loss at frame 220: loss_qvalue=nan.*last good checkpoint"):
        run(make_cfg(TINY), run_dir=tmp_path)
    assert [frames_of(p) for p in list_checkpoints(tmp_path)] == [100, 200]
    payload, _ = load_latest_checkpoint(tmp_path)
    assert all(torch.isfinite(v).all() for v in payload["state"]["loss"].values() if v.is_floating_point())
    assert not (tmp_path / "policy.pt").exists()


# -------------------------------------------------------------------------------------- processes: kill, SIGTERM


@pytest.mark.slow
def test_kill_9_then_resume_continues_from_the_last_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    proc = start(run_dir, "algo.frames=3000")
    wait_for_checkpoint(run_dir, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    latest = frames_of(list_checkpoints(run_dir)[-1])
    assert 0 < latest < 3000 and not (run_dir / "metrics.json").exists()
    out = subprocess.run(
        [
            sys.executable,
            "train.py",
            *SUB,
            "algo.frames=3000",
            f"resume={run_dir}",
            f"hydra.run.dir={tmp_path / 'resumed'}",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["resumed_from"] == latest
    assert metrics["frames"] == 3000 and metrics["status"] == "completed"
    assert (run_dir / "policy.pt").is_file()
    frames = [e["frames"] for e in metrics["evals"]]
    assert frames == sorted(frames) and frames[-1] == 3000


@pytest.mark.slow
def test_sigterm_writes_a_checkpoint_and_exits_0(tmp_path):
    run_dir = tmp_path / "run"
    proc = start(run_dir, "algo.frames=100000")
    try:
        wait_for_checkpoint(run_dir, proc)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0, (tmp_path / "run.log").read_text()[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "preempted" and metrics["frames"] < 100000
    assert frames_of(list_checkpoints(run_dir)[-1]) == metrics["frames"]
    assert not (run_dir / "policy.pt").exists()  # only a finished run has a policy.pt
    assert "continue with resume=" in (tmp_path / "run.log").read_text()


# ------------------------------------------------------------------------------ demonstration pre-training

# A drumming run that pre-trains 60 updates on 4 planner demonstrations, with a checkpoint every 20 of them.
PRETRAIN = [
    "experiment=drum_sac",
    "algo.frames=100",
    "algo.init_random_frames=100",
    "algo.eval_every=100",
    "algo.eval_episodes=1",
    "algo.batch_size=32",
    "algo.pretrain_updates=60",
    "algo.demo_limit=4",
    "algo.pretrain_log_every=20",
    "checkpoint.pretrain_every=20",
    "collector.frames_per_batch=50",
    "env.random_duration_s=2.0",
    "env.eval_video_s=0",
    "progress=false",
]


class SimulatedCrash(Exception):
    """What a kill does to a run: it stops between two updates, and only its checkpoints are left."""


def interrupt_pretraining_at(monkeypatch, n: int, action) -> None:
    """Make the ``n``-th pre-training update call ``action()`` first (a crash, or SIGTERM to this process)."""
    import blend_rl.neural.loop as loop

    real_update, calls = loop.update, []

    def counting(algo, batch, **kwargs):
        if kwargs.get("terms") == ("loss_qvalue", "loss_bc"):
            calls.append(1)
            if len(calls) == n:
                action()
        return real_update(algo, batch, **kwargs)

    monkeypatch.setattr(loop, "update", counting)


def final_weights(run_dir: Path) -> dict:
    payload, _ = load_latest_checkpoint(run_dir)
    return payload["state"]["loss"]


@pytest.mark.slow
def test_a_crash_during_pretraining_resumes_from_its_checkpoint_to_the_same_weights(tmp_path, monkeypatch):
    whole = run(make_cfg(PRETRAIN), run_dir=tmp_path / "whole")
    assert whole["demos"]["pretrain_updates"] == 60 and 0 < whole["pretrain_s"] <= whole["elapsed_s"]

    def crash():
        raise SimulatedCrash("killed")

    interrupt_pretraining_at(monkeypatch, 31, crash)
    with pytest.raises(SimulatedCrash):
        run(make_cfg(PRETRAIN), run_dir=tmp_path / "crashed")
    monkeypatch.undo()
    payload, _ = load_latest_checkpoint(tmp_path / "crashed")  # written after update 20 (and not after 30: 40 is due)
    assert payload["frames"] == 0 and payload["state"]["counters"]["pretrained"] == 20
    resumed = run(make_cfg(PRETRAIN + [f"resume={tmp_path / 'crashed'}"]), run_dir=tmp_path / "unused")
    assert resumed["status"] == "completed" and resumed["demos"]["pretrain_updates"] == 60
    assert resumed["evals"] == whole["evals"]
    expected, got = final_weights(tmp_path / "whole"), final_weights(tmp_path / "crashed")
    assert expected.keys() == got.keys()
    for key in expected:  # the same 60 pre-training updates on the same batches, then the same online updates
        assert torch.equal(expected[key], got[key]), key
    acc = __import__("tensorboard.backend.event_processing.event_accumulator", fromlist=["EventAccumulator"])
    events = acc.EventAccumulator(str(tmp_path / "crashed")).Reload()
    assert [e.step for e in events.Scalars("pretrain/bc")] == [20, 40, 60]  # the crashed session's 20, then 40, 60


@pytest.mark.slow
def test_sigterm_during_pretraining_checkpoints_the_updates_done(tmp_path, monkeypatch):
    interrupt_pretraining_at(monkeypatch, 30, lambda: os.kill(os.getpid(), signal.SIGTERM))
    metrics = run(make_cfg(PRETRAIN), run_dir=tmp_path)
    assert metrics["status"] == "preempted" and metrics["frames"] == 0 and metrics["evals"] == []
    assert metrics["demos"]["pretrain_updates"] == 30  # the update under way when SIGTERM came is finished
    payload, _ = load_latest_checkpoint(tmp_path)
    assert payload["state"]["counters"]["pretrained"] == 30
    assert not (tmp_path / "policy.pt").exists()


def test_saving_a_policy_draws_no_random_numbers(tmp_path):
    from blend_rl.neural.checkpoint import save_policy

    cfg, state = small_state()
    sig = {
        "observation_key": "observation",
        "observation_dim": 3,
        "action_kind": "continuous",
        "action_dim": 2,
        "action_low": [-1.0, -1.0],
        "action_high": [1.0, 1.0],
    }
    before = torch.get_rng_state()
    save_policy(tmp_path, state.algo, cfg, sig, 0)  # a mid-run save (policy_best.pt) must not shift the training
    assert torch.equal(torch.get_rng_state(), before)
    saved = torch.load(tmp_path / "policy.pt", weights_only=True)
    stacked = state.algo.loss.qvalue_network_params
    assert len(saved["q"]) == stacked.shape[0]
    assert all(torch.equal(a, b) for a, b in zip(saved["q"][0].values(), stacked[0].flatten_keys().values()))


def test_a_saved_policy_gives_its_soft_value_and_actor_parts(tmp_path):
    """policy.pt round trip through blend_rl.neural.saved_policy (re-exported by checkpoint): LoadedPolicy.soft_value
    is the fixed-noise mean of Q - alpha log pi, actor_parts the modules the actor runs."""
    from blend_rl.neural import checkpoint, saved_policy
    from blend_rl.shaping.transform import fixed_noise

    assert checkpoint.load_policy is saved_policy.load_policy and checkpoint.LoadedPolicy is saved_policy.LoadedPolicy
    cfg, state = small_state()
    sig = {
        "observation_key": "observation",
        "observation_dim": 3,
        "action_kind": "continuous",
        "action_dim": 2,
        "action_low": [-1.0, -1.0],
        "action_high": [1.0, 1.0],
    }
    saved_policy.save_policy(tmp_path, state.algo, cfg, sig, 0)
    policy = saved_policy.load_policy(tmp_path, signature=sig)
    obs = torch.randn(5, 3)
    parts = policy.actor_parts
    loc, scale = parts.net(obs)
    assert torch.equal(loc, parts.param_extractor(parts.mlp(obs))[0]) and loc.shape == (5, 2)
    assert torch.allclose(policy._dist(obs).loc, loc)  # the parts are the modules the actor itself runs
    assert set(parts.distribution_kwargs) >= {"low", "high"}
    value = policy.soft_value(8)
    eps = fixed_noise(8, 2)  # the same base noise: a = tanh(loc + scale * eps) in the box
    actions = torch.tanh(loc + scale * eps.unsqueeze(1))
    expected = (policy.q(obs, actions) - policy.alpha * policy.log_prob(obs, actions)).mean(0)
    assert torch.allclose(value.value(obs), expected, atol=1e-5)
    assert not torch.allclose(policy.soft_value(1).value(obs), expected, atol=1e-5)  # K matters
