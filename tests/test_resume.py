"""Resume means the same run, continued: its own saved config, only the budget may change, its own folder; nested
runs reused only when their config matches; what a resume without the buffer says; corrupt buffer files."""

import json
import re
import shutil
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from blend_rl.neural.checkpoint import list_checkpoints
from blend_rl.run import BlendError, load_saved_config, resume_config, run
from tests.conftest import TINY_SAC, compose_config

TINY = list(TINY_SAC)
VI = ["algo=soft_vi", "algo.iterations=5", "progress=false"]


@pytest.fixture(scope="module")
def neural_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("resume") / "run"
    run(compose_config(TINY), run_dir=run_dir)
    return run_dir


def copy_of(run_dir: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(run_dir, dst)
    return dst


@pytest.mark.parametrize(
    "override, named",
    [
        ("algo.actor_lr=0.001", "algo.actor_lr: 0.0003 there, 0.001 here"),
        ("algo.critic_lr=0.001", "algo.critic_lr: 0.0003 there, 0.001 here"),
        ("algo.batch_size=32", "algo.batch_size: 16 there, 32 here"),
        ("algo.utd_ratio=2", "algo.utd_ratio: 1.0 there, 2.0 here"),
        ("shaping=value", "shaping.modes: ['none'] there, ['value'] here"),
        ("env.time_limit=60", "env.time_limit: 50 there, 60 here"),
        ("collector.frames_per_batch=10", "collector.frames_per_batch: 20 there, 10 here"),
    ],
)
def test_anything_that_shapes_learning_is_refused_naming_both_values(neural_run, tmp_path, override, named):
    before = sorted(p.name for p in list_checkpoints(neural_run))
    with pytest.raises(
        BlendError,
        match=re.escape(named) + r".*Only the budget \(algo.frames, algo.steps, "
        r"algo.iterations, algo.subpolicy_frames, "
        r"algo.subpolicy_steps\) may change when a run is "
        r"resumed",
    ):
        run(compose_config([*TINY, override, f"resume={neural_run}"]), run_dir=tmp_path)
    assert sorted(p.name for p in list_checkpoints(neural_run)) == before
    assert not list((neural_run / ".hydra").glob("resume_*"))


def test_tabular_reward_weights_and_dynamics_are_refused(tmp_path):
    folder = tmp_path / "taxi"
    run(compose_config(VI), run_dir=folder)
    with pytest.raises(BlendError, match=r"env.wall_penalty: -?[\d.]+ there, -1.0 here"):
        run(compose_config([*VI, "env.wall_penalty=-1", f"resume={folder}"]), run_dir=tmp_path / "x")
    with pytest.raises(BlendError, match=r"env.rainy_probability: 1.0 there, 0.9 here"):
        run(compose_config([*VI, "env.rainy_probability=0.9", f"resume={folder}"]), run_dir=tmp_path / "x")


def test_a_longer_budget_continues_in_the_original_folder_with_a_session_record(neural_run, tmp_path, capsys, caplog):
    folder = copy_of(neural_run, tmp_path)
    metrics = run(compose_config([*TINY, "algo.frames=400", f"resume={folder}"]), run_dir=tmp_path / "new")
    assert metrics["resumed_from"] == 300 and metrics["frames"] == 400 and metrics["budget"] == 400
    assert f"run folder: {folder.resolve()}" in capsys.readouterr().out
    assert not (tmp_path / "new").exists()
    session = yaml.safe_load((folder / ".hydra" / "resume_1" / "config.yaml").read_text())
    assert session["algo"]["frames"] == 400 and session["resume"] == str(folder)
    assert "run folder:" in (folder / ".hydra" / "resume_1" / "train.log").read_text()
    assert json.loads((folder / "metrics.json").read_text())["budget"] == 400
    # the default checkpoint holds no replay buffer: the resume says so
    assert any(
        f"resuming {folder} at frame 300 with an empty replay buffer (its checkpoint holds none: "
        f"checkpoint.save_buffer=false); learning restarts after algo.init_random_frames=100 new frames are "
        f"collected" in r.getMessage()
        for r in caplog.records
    )
    # a second resume takes the budget of the last session
    assert resume_config(compose_config([]), folder, given=[]).algo.frames == 400


def test_resume_alone_takes_the_runs_own_config(neural_run):
    # the composed config is the default (tabular Taxi) one; only resume= was given on the command line
    cfg = resume_config(
        compose_config([f"resume={neural_run}"]),
        neural_run,
        given=[f"resume={neural_run}"],
        choices={"experiment": "taxi_blend"},
    )
    assert cfg.runner == "neural" and cfg.algo.name == "sac" and cfg.algo.frames == 300
    assert list(cfg.algo.hidden) == [16, 16] and cfg.resume == str(neural_run)
    # a budget given beside it is taken
    cfg = resume_config(
        compose_config(["experiment=sac_gym", "algo.frames=900", f"resume={neural_run}"]),
        neural_run,
        given=["experiment=sac_gym", "algo.frames=900", f"resume={neural_run}"],
        choices={"experiment": "sac_gym"},
    )
    assert cfg.algo.frames == 900 and cfg.algo.batch_size == 16 and cfg.env.time_limit == 50


def test_the_saved_config_is_read_as_data(tmp_path, monkeypatch):
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "config.yaml").write_text("runner: neural\nalgo:\n  name: ${oc.env:SECRET}\n  frames: 10\n")
    monkeypatch.setenv("SECRET", "leaked")
    cfg = load_saved_config(tmp_path)
    assert OmegaConf.to_container(cfg, resolve=True)["algo"]["name"] == "${oc.env:SECRET}"


def test_runs_that_cannot_resume_refuse_it_in_one_line(tmp_path):
    folder = tmp_path / "drum"
    (folder / ".hydra").mkdir(parents=True)
    cfg = compose_config(["experiment=drum_trajopt"])
    OmegaConf.save(cfg, folder / ".hydra" / "config.yaml")
    with pytest.raises(
        BlendError,
        match=rf"resume={folder}: runner=drum_trajopt cannot be resumed \(it "
        r"writes no checkpoints: one trajectory optimisation\); start it again",
    ):
        run(compose_config(["experiment=drum_trajopt", f"resume={folder}"]), run_dir=tmp_path / "x")
    with pytest.raises(
        BlendError,
        match=rf"resume={tmp_path / 'empty'}: no .hydra/config.yaml there, so it is not "
        r"a run folder of train.py",
    ):
        (tmp_path / "empty").mkdir()
        run(compose_config([f"resume={tmp_path / 'empty'}"]), run_dir=tmp_path / "x")


def test_a_resume_with_the_buffer_restores_it_and_says_what_is_not_restored(tmp_path, caplog):
    folder = tmp_path / "run"
    run(compose_config([*TINY, "checkpoint=with_buffer"]), run_dir=folder)
    caplog.set_level("INFO", logger="blend_rl.experiments.neural")
    metrics = run(
        compose_config([*TINY, "checkpoint=with_buffer", "algo.frames=400", f"resume={folder}"]),
        run_dir=tmp_path / "new",
    )
    assert metrics["resumed_from"] == 300 and metrics["status"] == "completed"
    messages = [r.getMessage() for r in caplog.records]
    assert (
        f"resuming {folder} at frame 300 with its replay buffer (300 transitions), weights, optimisers, "
        f"temperature and random-number states as checkpointed; the envs start new episodes (seeded 0 + frames; "
        f"an episode under way is not checkpointed), so the continuation is not bit-identical to an "
        f'uninterrupted run (README, "Faults and resuming")' in messages
    )
    assert not any("empty replay buffer" in m for m in messages)


def test_a_requeued_slurm_job_resumes_the_run_its_earlier_attempt_began(neural_run, tmp_path, monkeypatch):
    folder = copy_of(neural_run, tmp_path)
    with pytest.raises(BlendError, match="already holds a run"):  # not a requeue: a fresh run is refused
        run(compose_config([*TINY, "algo.frames=400"]), run_dir=folder)
    monkeypatch.setenv("SLURM_RESTART_COUNT", "1")
    with pytest.raises(BlendError, match=r"algo.actor_lr: 0.0003 there, 0.001 here"):  # another run: refused
        run(compose_config([*TINY, "algo.frames=400", "algo.actor_lr=0.001"]), run_dir=folder)
    metrics = run(compose_config([*TINY, "algo.frames=400"]), run_dir=folder)
    assert metrics["resumed_from"] == 300 and metrics["frames"] == 400 and metrics["status"] == "completed"
    assert (folder / ".hydra" / "resume_1" / "config.yaml").is_file()


def test_a_corrupt_newest_buffer_falls_back_to_the_previous_checkpoint(tmp_path):
    folder = tmp_path / "run"
    run(compose_config([*TINY, "checkpoint=with_buffer", "checkpoint.every=100"]), run_dir=folder)
    newest = list_checkpoints(folder)[-1]
    buffer = newest.with_name(newest.name.replace(".pt", ".buffer.pt"))
    buffer.write_bytes(buffer.read_bytes()[:500])
    with pytest.warns(
        UserWarning,
        match=r"cannot read checkpoint .*ckpt_000000000300.pt \(CheckpointError: cannot "
        r"read replay buffer .*ckpt_000000000300.buffer.pt",
    ):
        metrics = run(
            compose_config(
                [*TINY, "checkpoint=with_buffer", "checkpoint.every=100", "algo.frames=400", f"resume={folder}"]
            ),
            run_dir=tmp_path / "new",
        )
    assert metrics["resumed_from"] == 200 and metrics["frames"] == 400 and metrics["status"] == "completed"
    assert [p.name for p in list_checkpoints(folder)] == ["ckpt_000000000300.pt", "ckpt_000000000400.pt"]


def test_nested_runs_are_reused_only_when_their_config_matches(tmp_path, monkeypatch):
    import blend_rl.experiments.neural_blend as nb

    cfg = compose_config(["experiment=taxi_blend_neural", "algo.frames=500"])
    folder = tmp_path / "subpolicies" / "walls"
    changes = {
        "env.subreward": "walls",
        "shaping.modes": ["none"],
        "shaping.subpolicies": None,
        "shaping.prior_fade": None,
        "algo.frames": 500,
    }
    sub = cfg.copy()
    for key, value in {**changes, "runner": "neural", "resume": None}.items():
        OmegaConf.update(sub, key, value, force_add=True)
    (folder / ".hydra").mkdir(parents=True)
    OmegaConf.save(sub, folder / ".hydra" / "config.yaml", resolve=True)
    (folder / "metrics.json").write_text(json.dumps({"status": "completed", "frames": 500, "modes": {}}))
    trained = []
    monkeypatch.setattr(nb, "run_neural", lambda c, f: trained.append(f) or {"status": "completed"})
    assert nb._child(cfg, folder, **changes)["frames"] == 500 and trained == []  # reused
    nb._child(cfg, folder, **{**changes, "algo.frames": 800})  # a longer budget: resumed, not reused
    assert trained == [folder]
    with pytest.raises(
        ValueError,
        match=rf"the nested run {folder} was trained with other settings \(algo.gamma: "
        r"0.99 there, 0.9 here\)",
    ):
        nb._child(
            compose_config(["experiment=taxi_blend_neural", "algo.frames=500", "algo.gamma=0.9"]), folder, **changes
        )
