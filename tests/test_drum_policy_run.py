"""A drum_sac policy run (one tiny subprocess training, shared by this file's tests through ``policy_run``): its
validation F1, TensorBoard figures and video, evaluate.py on it (and its refusals of unfit folders), and the drum
policy and training benches."""

import json

import pytest
import torch
from conftest import REPO, cli
from conftest import TINY_DRUM as TINY
from hydra import compose, initialize_config_dir
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from blend_rl.envs.drumkit.env import DrumKitEnv
from blend_rl.run import BlendError
from blend_rl.schema import register_configs

register_configs()


def eval_cfg(overrides):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="evaluate", overrides=overrides + ["progress=false"])


@pytest.fixture(scope="module")
def policy_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("drum_sac") / "run"
    out = cli("train.py", "experiment=drum_sac", *TINY, "env.eval_video_s=1.0", f"hydra.run.dir={run_dir}")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "validation scores: F1" in out.stdout
    return run_dir


@pytest.mark.slow
def test_drum_sac_logs_validation_figures_and_video(policy_run):
    metrics = json.loads((policy_run / "metrics.json").read_text())
    assert metrics["status"] == "completed" and metrics["env"] == "drumkit"
    last = metrics["evals"][-1]
    assert {"f1", "timing_mean_abs_ms", "velocity_error", "missed"} <= set(last)
    entry = metrics["modes"]["none"]
    assert {"final_f1", "best_f1", "frames_to_f1_0.9", "frames_to_f1_0.95"} <= set(entry)
    assert 0.0 <= entry["final_f1"] <= 1.0
    assert (policy_run / "policy.pt").is_file()
    best = torch.load(policy_run / "policy_best.pt", weights_only=True)  # the best validation F1 so far
    assert best["frames"] == max(metrics["evals"], key=lambda e: e["f1"])["frames"]
    acc = EventAccumulator(str(policy_run), size_guidance={"scalars": 0, "images": 0})
    acc.Reload()
    assert {"eval/drum/f1", "eval/drum/missed", "eval/return", "pretrain/bc"} <= set(acc.Tags()["scalars"])
    videos = acc.Images("eval/video")  # TensorBoard stores videos as animated GIF "images"
    assert len(videos) == len(metrics["evals"]) and videos[0].encoded_image_string[:3] == b"GIF"


@pytest.mark.slow
def test_evaluate_plays_a_policy_run(policy_run, tmp_path):
    from blend_rl.drum.media import video_has_audio

    out_dir = tmp_path / "eval"
    out = cli(
        "evaluate.py",
        f"run={policy_run}",
        "score=[[0.0,snare,90],[0.6,tom,70]]",
        f"out={out_dir}",
        "video=true",
        "progress=false",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "(learned policy)" in out.stdout and "F1" in out.stdout
    for name in ("hits.csv", "eval.json", "timeline.png", "performance.mp4"):
        assert (out_dir / name).is_file(), name
    ev = json.loads((out_dir / "eval.json").read_text())
    assert ev["source"] == "policy" and ev["n_notes"] == 2 and ev["run"] == str(policy_run)
    assert ev["policy_file"] == "policy.pt"
    assert video_has_audio(out_dir / "performance.mp4")
    out = cli("evaluate.py", f"run={policy_run}", "policy=best", f"out={tmp_path / 'best'}", "progress=false")
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads((tmp_path / "best" / "eval.json").read_text())["policy_file"] == "policy_best.pt"


@pytest.mark.slow
def test_policy_bench_selects_on_fresh_generator_scores(policy_run, tmp_path):
    from blend_rl.drum.policy import VALIDATION_SEED, validation_scores

    figures = []
    for i in range(2):
        out = cli(
            "bench/drum_policy.py",
            "--run",
            str(policy_run),
            "--no-planner",
            "--plays",
            "1",
            "--generated",
            "3",
            "--out",
            str(tmp_path / f"b{i}.json"),
        )
        assert out.returncode == 0, out.stderr[-3000:]
        assert "3 generated scores" in out.stdout
        figures.append(json.loads((tmp_path / f"b{i}.json").read_text())["summary"]["generated"])
    g = figures[0]
    assert figures[0] == figures[1]  # one seeded play each: the same figures every time
    assert g["scores"] == 3 and 0.0 <= g["f1_min"] <= g["f1"] <= 1.0 and g["seed"] == VALIDATION_SEED + 1
    env = DrumKitEnv(random_duration_s=8.0)  # not the validation scores
    assert not {s.notes for s in validation_scores(env, 8)} & {s.notes for s in validation_scores(env, 3, g["seed"])}


@pytest.mark.slow
def test_training_bench_projects_a_run_from_its_phases():
    out = cli(
        "bench/drum_training.py",
        "--threads",
        "1",
        "--repeats",
        "1",
        "--updates",
        "5",
        "--frames",
        "20",
        "--demos",
        "1",
        "--no-eval",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.strip().splitlines()
    assert "80000 pre-training updates, 100000 frames" in out.stdout  # the run's own config
    projection = next(line for line in lines if line.startswith("1 thread(s):"))
    assert "updates/s" in projection and "projected run" in projection and "pre-training" in projection
    assert lines[-1] == "projected run time, 1 / 1 thread(s): 1.00"


def test_evaluate_refuses_unfit_policy_folders(policy_run, tmp_path):
    from blend_rl.experiments.drum_trajopt import evaluate_run

    blend = tmp_path / "blend"
    (blend / ".hydra").mkdir(parents=True)
    (blend / ".hydra" / "config.yaml").write_text("runner: neural_blend\nenv: {kind: drumkit}\n")
    with pytest.raises(BlendError, match="drum_blend run holding several policies.*modes"):
        evaluate_run(eval_cfg([f"run={blend}"]))
    unfinished = tmp_path / "unfinished"
    (unfinished / ".hydra").mkdir(parents=True)
    (unfinished / ".hydra" / "config.yaml").write_text((policy_run / ".hydra" / "config.yaml").read_text())
    with pytest.raises(BlendError, match="holds no policy.pt.*experiment=drum_sac"):
        evaluate_run(eval_cfg([f"run={unfinished}"]))
    other_kit = tmp_path / "other_kit"
    (other_kit / ".hydra").mkdir(parents=True)
    text = (policy_run / ".hydra" / "config.yaml").read_text().replace("n_upcoming: 4", "n_upcoming: 2")
    (other_kit / ".hydra" / "config.yaml").write_text(text)
    (other_kit / "policy.pt").write_bytes((policy_run / "policy.pt").read_bytes())
    with pytest.raises(BlendError, match=r"expects observations of 47 .*its kit config gives 39 .*retrain it"):
        evaluate_run(eval_cfg([f"run={other_kit}"]))
