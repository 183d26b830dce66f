"""Experiment trackers beside TensorBoard and CSV: W&B (offline) and MLflow (a file store), read back after logging.

Both are optional extras (``pip install -e ".[wandb,mlflow]"``); without them their tests are skipped.
"""

import json
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import need_extra
from omegaconf import OmegaConf

from blend_rl.logging import MLFLOW_ID_FILE, WANDB_ID_FILE, Logger

REPO = Path(__file__).resolve().parents[1]
CFG = OmegaConf.create({"algo": {"name": "sac", "actor_lr": 3e-4, "hidden": [16, 16]}, "seed": 3})


@pytest.fixture
def tracker_env(tmp_path, monkeypatch):
    """W&B offline with its caches in tmp_path; no user setting leaks in."""
    for key in ("WANDB_MODE", "WANDB_PROJECT", "WANDB_DIR", "MLFLOW_TRACKING_URI"):
        monkeypatch.delenv(key, raising=False)
    for key, sub in (("WANDB_CACHE_DIR", "cache"), ("WANDB_CONFIG_DIR", "config"), ("WANDB_DATA_DIR", "data")):
        monkeypatch.setenv(key, str(tmp_path / "wandb_home" / sub))
    return tmp_path


def wandb_records(run_dir: Path) -> list:
    """Every record of the run's offline ``.wandb`` file (W&B's LevelDB-style log: 32 KiB blocks of chunks, each
    ``crc32 (4) | length (2) | type (1: full, 2: first, 3: middle, 4: last)`` + data, after a 7-byte header)."""
    from wandb.proto import wandb_internal_pb2 as pb

    (path,) = run_dir.glob("wandb/offline-run-*/run-*.wandb")
    data, block = path.read_bytes(), 32768
    assert data[:4] == b":W&B"
    pos, parts, out = 7, b"", []
    while pos + 7 <= len(data):
        left = block - pos % block
        if left < 7:  # a block's tail too short for a chunk header is padding
            pos += left
            continue
        _crc, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        if kind == 0 and length == 0:
            pos += left
            continue
        parts += data[pos + 7 : pos + 7 + length]
        pos += 7 + length
        if kind in (1, 4):
            record = pb.Record()
            record.ParseFromString(parts)
            out.append(record)
            parts = b""
    return out


def wandb_logged(run_dir: Path) -> dict:
    """History rows, config, summary and artifacts of the run's offline W&B file (W&B's service process may still
    be writing it when ``finish`` returns: read once its exit record is in)."""
    t0 = time.monotonic()
    records = wandb_records(run_dir)
    while not any(r.WhichOneof("record_type") == "exit" for r in records) and time.monotonic() - t0 < 60:
        time.sleep(0.5)
        records = wandb_records(run_dir)
    rows, config, summary, artifacts = [], {}, {}, []
    for r in records:
        kind = r.WhichOneof("record_type")
        if kind == "history":
            rows.append({i.key or "/".join(i.nested_key): json.loads(i.value_json) for i in r.history.item})
        elif kind == "config":
            config.update({i.key: json.loads(i.value_json) for i in r.config.update})
        elif kind == "summary":
            summary.update({i.key or "/".join(i.nested_key): json.loads(i.value_json) for i in r.summary.update})
        elif kind == "artifact":
            artifacts.append((r.artifact.type, [m.path for m in r.artifact.manifest.contents]))
    return {"rows": rows, "config": config, "summary": summary, "artifacts": artifacts}


def log_a_run(run_dir: Path, backends) -> None:
    logger = Logger(run_dir, backends)
    for step in (0, 100, 200):
        logger.scalars({"eval/return": step / 10.0, "train/loss_qvalue": 1.0 / (step + 1)}, step)
    clip = np.zeros((4, 16, 16, 3), dtype=np.uint8)
    clip[:, 4:12, 4:12] = 200
    logger.video("eval/video", clip, 200, fps=4)
    (run_dir / "metrics.json").write_text(json.dumps({"frames": 200}) + "\n")
    logger.hparams(CFG, {"hparams/none/final_return": 20.0})
    logger.close()


def test_wandb_offline_logs_scalars_hparams_video_and_metrics(tracker_env):
    need_extra("wandb")
    run_dir = tracker_env / "run"
    log_a_run(run_dir, ["csv", "wandb"])
    got = wandb_logged(run_dir)
    returns = {row["step"]: row["eval/return"] for row in got["rows"] if "eval/return" in row}
    assert returns == {0: 0.0, 100: 10.0, 200: 20.0}
    video = [row for row in got["rows"] if "eval/video/_type" in row]
    assert len(video) == 1 and video[0]["eval/video/_type"] == "video-file" and video[0]["step"] == 200
    assert (next(run_dir.glob("wandb/offline-run-*")) / "files" / video[0]["eval/video/path"]).stat().st_size > 0
    assert (run_dir / "videos" / "eval_video_000000200.mp4").stat().st_size > 0
    assert got["config"]["algo.actor_lr"] == 3e-4 and got["config"]["seed"] == 3
    assert got["summary"]["hparams/none/final_return"] == 20.0
    assert ("metrics", ["metrics.json"]) in got["artifacts"]
    assert (run_dir / "scalars.csv").read_text().count("eval/return") == 3  # several backends at once
    assert (run_dir / WANDB_ID_FILE).read_text().strip() in str(next(run_dir.glob("wandb/offline-run-*")))


def test_mlflow_file_store_logs_scalars_hparams_video_and_metrics(tracker_env):
    need_extra("mlflow")
    from mlflow.tracking import MlflowClient

    run_dir = tracker_env / "run"
    log_a_run(run_dir, ["mlflow"])
    client = MlflowClient(tracking_uri=(run_dir / "mlruns").resolve().as_uri())
    run = client.get_run((run_dir / MLFLOW_ID_FILE).read_text().strip())
    assert run.info.status == "FINISHED" and run.info.run_name == "run"
    history = {m.step: m.value for m in client.get_metric_history(run.info.run_id, "eval/return")}
    assert history == {0: 0.0, 100: 10.0, 200: 20.0}
    assert run.data.params["algo.actor_lr"] == "0.0003" and run.data.params["algo.hidden"] == "[16, 16]"
    assert run.data.metrics["hparams/none/final_return"] == 20.0
    assert {a.path for a in client.list_artifacts(run.info.run_id)} == {"metrics.json", "videos"}
    assert [a.path for a in client.list_artifacts(run.info.run_id, "videos")] == ["videos/eval_video_000000200.mp4"]


def test_mlflow_resumed_run_continues_the_same_run(tracker_env):
    need_extra("mlflow")
    from mlflow.tracking import MlflowClient

    run_dir = tracker_env / "run"
    log_a_run(run_dir, ["mlflow"])
    first = (run_dir / MLFLOW_ID_FILE).read_text().strip()
    logger = Logger(run_dir, ["mlflow"], purge_step=201)
    logger.scalar("eval/return", 30.0, 300)
    logger.hparams(OmegaConf.merge(CFG, {"algo": {"frames": 300}}), {"hparams/none/final_return": 30.0})
    logger.close()
    assert (run_dir / MLFLOW_ID_FILE).read_text().strip() == first
    client = MlflowClient(tracking_uri=(run_dir / "mlruns").resolve().as_uri())
    assert {m.step for m in client.get_metric_history(first, "eval/return")} == {0, 100, 200, 300}
    assert client.get_run(first).data.params["algo.frames"] == "300"


def test_tracker_backends_fail_with_one_clear_line(tracker_env):
    with pytest.raises(ValueError, match=r"unknown logger backend\(s\) \['neptune'\]"):
        Logger(tracker_env / "a", ["neptune"])
    need_extra("wandb")
    with pytest.raises(ValueError, match="logger.wandb.mode='sometimes'; choose online, offline or disabled"):
        Logger(tracker_env / "b", ["wandb"], wandb={"mode": "sometimes"})


@pytest.mark.slow
def test_training_run_logs_to_tensorboard_wandb_and_mlflow_at_once(tracker_env):
    need_extra("wandb")
    need_extra("mlflow")
    run_dir = tracker_env / "run"
    env = {k: v for k, v in os.environ.items() if k not in ("WANDB_MODE", "WANDB_PROJECT", "MLFLOW_TRACKING_URI")}
    out = subprocess.run(
        [
            sys.executable,
            "train.py",
            "experiment=sac_gym",
            "env=pusher",
            "algo.hidden=[16,16]",
            "algo.batch_size=16",
            "algo.frames=200",
            "algo.init_random_frames=100",
            "algo.eval_every=100",
            "algo.eval_episodes=1",
            "algo.log_every=100",
            "env.time_limit=50",
            "collector.frames_per_batch=50",
            "progress=false",
            "logger=wandb",
            "logger.backends=[tensorboard,wandb,mlflow]",
            f"hydra.run.dir={run_dir}",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
        env={**env, "OMP_NUM_THREADS": "1"},
    )
    assert out.returncode == 0, out.stderr[-3000:]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    evals = {e["frames"]: e["return"] for e in metrics["evals"]}
    got = wandb_logged(run_dir)
    assert {row["step"]: row["eval/return"] for row in got["rows"] if "eval/return" in row} == pytest.approx(evals)
    assert got["config"]["algo.frames"] == 200
    assert ("metrics", ["metrics.json"]) in got["artifacts"]
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=(run_dir / "mlruns").resolve().as_uri())
    run_id = (run_dir / MLFLOW_ID_FILE).read_text().strip()
    assert {m.step: m.value for m in client.get_metric_history(run_id, "eval/return")} == pytest.approx(evals)
    assert list(run_dir.glob("events.out.tfevents.*"))
