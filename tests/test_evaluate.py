"""train.py experiment=drum_trajopt and evaluate.py end to end on a tiny score; evaluate's own folder (the run's
files stay byte for byte); the gymnasium branch (Taxi one-hot, Pusher with video); evaluate's bad-input messages."""

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from blend_rl.drum.metrics import EVAL_KEYS
from blend_rl.run import BlendError
from blend_rl.schema import register_configs

REPO = Path(__file__).resolve().parents[1]
SCORES = REPO / "data" / "scores"  # the README's example scores (in the repository)
TINY_SCORE = "score=[[0.0,snare,90],[0.6,tom,70]]"
TINY = ["experiment=drum_trajopt", "algo.iterations=150", "algo.calibration_iterations=30", "progress=false"]
register_configs()


def cli(script, *args, cwd=REPO):
    return subprocess.run(
        [sys.executable, str(REPO / script), *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


def digests(folder):
    """sha256 of every file below ``folder`` except the evaluations' own ``evaluate/`` folder."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.relative_to(folder).parts[0] != "evaluate"
    }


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
    from blend_rl.video import video_frames

    frames = video_frames(video)
    assert frames.shape[1:] == (360, 480, 3) and frames.shape[0] >= 25 * 2  # >= 2 s at 25 fps, 480x360
    assert not (tmp_path / ".hydra").exists()
    assert not list(out_dir.glob(".*tmp*"))  # the atomic write left no temporary file


@pytest.mark.slow
def test_evaluate_leaves_the_run_files_untouched(tiny_run):
    """Without out=, every evaluation writes into <run>/evaluate/<score>_<seed>/; the training-time eval.json,
    hits.csv, timeline.png (and everything else in the run folder) stay byte for byte."""
    from blend_rl.experiments.drum_trajopt import evaluate_run

    before = digests(tiny_run)
    assert {"eval.json", "hits.csv", "timeline.png", "trajectory.npz", "metrics.json"} <= set(before)
    ev = evaluate_run(eval_cfg([f"run={tiny_run}"]))  # the run's own score, its stored trajectory
    own = tiny_run / "evaluate" / "inline_0"
    assert ev["source"] == "stored trajectory" and ev["f1"] == 1.0
    assert {p.name for p in own.iterdir()} == {"eval.json", "hits.csv", "timeline.png"}
    ev = evaluate_run(eval_cfg([f"run={tiny_run}", "score=[[0.0,tom,80],[0.6,snare,100]]", "seed=3"]))
    other = tiny_run / "evaluate" / "inline_3"
    assert ev["source"] == "re-optimised" and ev["f1"] == 1.0
    assert (other / "eval_trajectory.npz").is_file() and (other / "hits.csv").is_file()
    assert json.loads((own / "eval.json").read_text())["source"] == "stored trajectory"  # not overwritten either
    assert digests(tiny_run) == before
    with pytest.raises(BlendError, match=r"out=.* is the run folder itself: its training-time eval\.json"):
        evaluate_run(eval_cfg([f"run={tiny_run}", f"out={tiny_run}"]))
    assert digests(tiny_run) == before


@pytest.mark.slow
def test_drop_unknown_hint_works_on_evaluate(tiny_run, tmp_path):
    """The score error's hint (drop_unknown=true) is an evaluate key: the hi-hat note is dropped, and what is left
    is the run's own score, so its stored trajectory plays."""
    from blend_rl.experiments.drum_trajopt import evaluate_run

    score = "score=[[0.0,snare,90],[0.3,hihat,80],[0.6,tom,70]]"
    with pytest.raises(BlendError, match="set drop_unknown=true to drop them"):
        evaluate_run(eval_cfg([f"run={tiny_run}", score, f"out={tmp_path / 'a'}"]))
    assert not (tmp_path / "a").exists()
    ev = evaluate_run(eval_cfg([f"run={tiny_run}", score, "drop_unknown=true", f"out={tmp_path / 'b'}"]))
    assert ev["source"] == "stored trajectory" and ev["f1"] == 1.0 and ev["n_notes"] == 2


@pytest.mark.parametrize(
    "override, message",
    [
        ("window_s=-1", "window_s=-1.0: must be a positive number of seconds"),
        ("window_s=nan", "window_s=nan: must be a positive number"),
        ("episodes=0", "episodes=0: must be an integer >= 1"),
        ("video_fps=0", "video_fps=0: must be an integer >= 1"),
        ("video_width=481", "video_width=481: must be an even number of pixels"),
        ("seed=-1", "seed=-1: must be an integer >= 0"),
        ("policy=latest", "policy='latest': must be final (policy.pt) or best (policy_best.pt)"),
    ],
)
def test_bad_evaluate_inputs_are_refused_before_anything_runs(override, message, tmp_path):
    from blend_rl.experiments.drum_trajopt import evaluate_run

    with pytest.raises(BlendError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        evaluate_run(eval_cfg([f"run={tmp_path / 'never_read'}", override]))


@pytest.mark.slow
def test_bad_window_on_the_command_line_is_one_line_before_the_performance(tmp_path):
    out = cli("evaluate.py", "window_s=-1", f"out={tmp_path / 'eval'}")  # the shipped policy: never played
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines() == [
        "error: window_s=-1.0: must be a positive number of seconds (the +- onset matching window, e.g. window_s=0.05)"
    ]
    assert not (tmp_path / "eval").exists()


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
    with pytest.raises(BlendError, match="'taxi_blend' run on env None, which evaluate.py does not play"):
        evaluate_run(eval_cfg([f"run={taxi}"]))
    broken = tmp_path / "broken"
    shutil.copytree(tiny_run / ".hydra", broken / ".hydra")
    with pytest.raises(BlendError, match=r"trajectory file .*trajectory.npz does not exist"):
        evaluate_run(eval_cfg([f"run={broken}"]))
    (broken / "trajectory.npz").write_bytes(b"\x00" * 100)
    with pytest.raises(BlendError, match="cannot read trajectory file .*python train.py experiment=drum_trajopt"):
        evaluate_run(eval_cfg([f"run={broken}"]))


# ------------------------------------------------------------------------------------------ the gymnasium branch

GYM_TINY = [
    "experiment=sac_gym",
    "algo.hidden=[16,16]",
    "algo.batch_size=16",
    "algo.frames=200",
    "algo.init_random_frames=100",
    "algo.eval_every=100",
    "algo.eval_episodes=1",
    "algo.log_every=100",
    "env.time_limit=30",
    "checkpoint.every=100",
    "collector.frames_per_batch=20",
    "progress=false",
]


def _train(run_dir, overrides):
    from conftest import compose_config

    from blend_rl.run import run

    run(compose_config(GYM_TINY + overrides), run_dir=run_dir)
    return run_dir


@pytest.fixture(scope="module")
def taxi_run(tmp_path_factory):
    return _train(tmp_path_factory.mktemp("gym") / "taxi", ["algo=soft_q", "env=taxi_onehot"])


@pytest.fixture(scope="module")
def pusher_run(tmp_path_factory):
    return _train(tmp_path_factory.mktemp("gym") / "pusher", ["env=pusher"])


@pytest.mark.slow
def test_gym_branch_plays_a_taxi_run_into_its_own_folder(taxi_run):
    from blend_rl.experiments.drum_trajopt import evaluate_run

    before = digests(taxi_run)
    ev = evaluate_run(eval_cfg([f"run={taxi_run}", "episodes=6", "seed=2"]))
    folder = taxi_run / "evaluate" / "taxi_onehot_2"
    assert json.loads((folder / "eval.json").read_text()) == json.loads(json.dumps(ev))
    assert ev["algo"] == "soft_q" and ev["episodes"] == 6 and len(ev["returns"]) == 6 and ev["video"] is None
    assert ev["return_mean"] == pytest.approx(sum(ev["returns"]) / 6)
    assert ev["return_std"] >= 0 and all(length <= 30 for length in ev["lengths"])  # env.time_limit of the run
    lo, hi = ev["return_ci95"]
    assert lo <= ev["return_mean"] <= hi and min(ev["returns"]) <= lo and hi <= max(ev["returns"])
    again = evaluate_run(eval_cfg([f"run={taxi_run}", "episodes=6", "seed=2", f"out={folder.parent / 'again'}"]))
    assert again["returns"] == ev["returns"]  # the same seed, the same episodes
    assert digests(taxi_run) == before  # policy.pt, metrics.json, checkpoints: untouched
    with pytest.raises(BlendError, match="video=true renders MuJoCo envs .* leave video out"):
        evaluate_run(eval_cfg([f"run={taxi_run}", "video=true"]))
    with pytest.raises(BlendError, match="score= plays drumming runs"):
        evaluate_run(eval_cfg([f"run={taxi_run}", TINY_SCORE]))


@pytest.mark.slow
def test_gym_branch_writes_a_pusher_video_that_decodes(pusher_run):
    from blend_rl.video import video_frames

    out = cli("evaluate.py", f"run={pusher_run}", "episodes=2", "video=true", "progress=false")
    assert out.returncode == 0, out.stderr[-3000:]
    folder = pusher_run / "evaluate" / "pusher_0"
    assert f"-> {folder.resolve()}: eval.json, performance.mp4" in out.stdout
    assert "return " in out.stdout and "95 % CI" in out.stdout
    ev = json.loads((folder / "eval.json").read_text())
    assert ev["algo"] == "sac" and ev["env_id"] == "Pusher-v5" and ev["episodes"] == 2
    frames = video_frames(folder / "performance.mp4")
    # every step of the first episode plus its reset, at gymnasium's 480x360 rgb_array, playing at render_fps
    assert frames.shape == (ev["lengths"][0] + 1, 360, 480, 3) and ev["video_frames"] == frames.shape[0]
    assert ev["video_fps"] == 20.0 and frames.std() > 1.0  # Pusher-v5 renders at 20 fps; not a blank picture
    assert not list(folder.glob(".*tmp*"))


@pytest.mark.slow
def test_blend_runs_and_tabular_runs_are_named(tmp_path):
    from blend_rl.experiments.drum_trajopt import evaluate_run

    blend = tmp_path / "blend"
    (blend / ".hydra").mkdir(parents=True)
    (blend / ".hydra" / "config.yaml").write_text("experiment_name: neural_blend\nenv: {kind: gym}\n")
    with pytest.raises(BlendError, match=r"blend run holding several policies; pick one, e\.g\. run=.*modes/value"):
        evaluate_run(eval_cfg([f"run={blend}"]))
