"""train.py experiment=drum_trajopt and evaluate.py end to end on a tiny score; evaluate's bad-input messages."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from blend_rl.config import register_configs
from blend_rl.drum.metrics import EVAL_KEYS
from blend_rl.run import BlendError

REPO = Path(__file__).resolve().parents[1]
SCORES = Path(__file__).resolve().parents[1] / "data" / "scores"
TINY_SCORE = "score=[[0.0,snare,90],[0.6,tom,70]]"
TINY = ["experiment=drum_trajopt", "algo.iterations=150", "algo.calibration_iterations=30", "progress=false"]
register_configs()


def cli(script, *args):
    return subprocess.run([sys.executable, script, *args], cwd=REPO, capture_output=True, text=True, timeout=300)


def eval_cfg(overrides):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="evaluate", overrides=overrides + ["progress=false"])


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("drum") / "run"
    out = cli("train.py", *TINY, TINY_SCORE, f"hydra.run.dir={run_dir}")
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"run folder: {run_dir}" in out.stdout and "F1 1.000" in out.stdout
    return run_dir


@pytest.mark.slow
def test_train_writes_the_run_folder(tiny_run):
    for name in (".hydra/config.yaml", "trajectory.npz", "metrics.json", "hits.csv", "eval.json", "timeline.png"):
        assert (tiny_run / name).is_file(), name
    metrics = json.loads((tiny_run / "metrics.json").read_text())
    assert metrics["algo"] == "trajopt" and metrics["env"] == "drumkit" and metrics["n_notes"] == 2
    assert metrics["eval"]["f1"] == 1.0 and len(metrics["styles"]) == 2
    acc = EventAccumulator(str(tiny_run), size_guidance={"scalars": 0})
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"train/loss", "train/promp", "train/vaj", "train/timing/f1", "eval/f1", "eval/timing_mean_abs_ms"} <= tags
    assert len(acc.Scalars("train/loss")) == metrics["iterations"]


@pytest.mark.slow
def test_evaluate_plays_the_stored_trajectory_and_writes_video(tiny_run, tmp_path):
    from blend_rl.drum.media import video_has_audio

    out_dir = tmp_path / "eval"
    out = cli("evaluate.py", f"run={tiny_run}", TINY_SCORE, f"out={out_dir}", "video=true", "progress=false")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "(stored trajectory)" in out.stdout
    lines = (out_dir / "hits.csv").read_text().splitlines()
    assert lines[0] == "time_s,pad,velocity"
    assert [line.split(",")[1] for line in lines[1:]] == ["snare", "tom"]
    ev = json.loads((out_dir / "eval.json").read_text())
    assert set(EVAL_KEYS) <= set(ev) and ev["source"] == "stored trajectory"
    assert ev["f1"] == 1.0 and ev["timing_mean_abs_ms"] <= 2.0
    assert (out_dir / "timeline.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    video = out_dir / "performance.mp4"
    assert video.stat().st_size > 5000
    assert video_has_audio(video)
    assert not (tmp_path / ".hydra").exists()


@pytest.mark.slow
def test_evaluate_reoptimises_for_another_score(tiny_run, tmp_path):
    from blend_rl.experiments.drum_trajopt import evaluate_run

    cfg = eval_cfg([f"run={tiny_run}", "score=[[0.0,tom,80],[0.6,snare,100]]", f"out={tmp_path}"])
    ev = evaluate_run(cfg)
    assert ev["source"] == "re-optimised" and ev["f1"] == 1.0
    assert (tmp_path / "eval_trajectory.npz").is_file() and (tmp_path / "hits.csv").is_file()


@pytest.mark.slow
def test_missing_run_folder_names_path_and_command(tmp_path):
    missing = tmp_path / "no_such_run"
    out = cli("evaluate.py", f"run={missing}", "score=x.mid")
    assert out.returncode == 2
    assert f"run folder {missing} does not exist" in out.stderr
    assert "python train.py experiment=drum_trajopt" in out.stderr and "Traceback" not in out.stderr
    assert not missing.exists()


@pytest.mark.slow
def test_bad_score_is_refused_cleanly(tiny_run, tmp_path):
    out = cli("evaluate.py", f"run={tiny_run}", "score=[[0.0,snare,90],[0.1,tom,90]]", f"out={tmp_path}")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "closer than the playable minimum" in out.stderr
    from blend_rl.experiments.drum_trajopt import evaluate_run

    garbage = tmp_path / "garbage.mid"
    garbage.write_bytes(b"this is no MIDI file")
    with pytest.raises(BlendError, match="garbage.mid"):
        evaluate_run(eval_cfg([f"run={tiny_run}", f"score={garbage}", f"out={tmp_path}"]))


@pytest.mark.slow
def test_folders_that_are_not_trajopt_runs(tiny_run, tmp_path):
    from blend_rl.experiments.drum_trajopt import evaluate_run

    with pytest.raises(BlendError, match=r"has no \.hydra/config\.yaml.*python train.py experiment=drum_trajopt"):
        evaluate_run(eval_cfg([f"run={tmp_path}"]))
    taxi = tmp_path / "taxi"
    (taxi / ".hydra").mkdir(parents=True)
    (taxi / ".hydra" / "config.yaml").write_text("experiment_name: taxi_blend\n")
    with pytest.raises(BlendError, match="'taxi_blend' run on env None, not a drumming run"):
        evaluate_run(eval_cfg([f"run={taxi}"]))
    broken = tmp_path / "broken"
    shutil.copytree(tiny_run / ".hydra", broken / ".hydra")
    with pytest.raises(BlendError, match=r"trajectory file .*trajectory.npz does not exist"):
        evaluate_run(eval_cfg([f"run={broken}"]))
    (broken / "trajectory.npz").write_bytes(b"\x00" * 100)
    with pytest.raises(BlendError, match="is not a readable trajectory file.*python train.py experiment=drum_trajopt"):
        evaluate_run(eval_cfg([f"run={broken}"]))
