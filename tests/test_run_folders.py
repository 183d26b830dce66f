"""Run folders belong to one run: refusal of a fresh run into a run's folder, overwrite=true, the lock, temporary
files of a killed write, FAILED marks, train.log, and folder names that say what ran."""

import json
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from blend_rl.neural.checkpoint import Checkpointer, list_checkpoints
from blend_rl.run import BlendError, run
from blend_rl.run_folder import FAILED_FILE, LOCK_FILE, atomic_write, clean_temporary_files, read_lock
from tests.conftest import compose_config

REPO = Path(__file__).resolve().parents[1]
# soft value iteration, 5 iterations: a whole taxi_blend run in a few seconds
VI = ["algo=soft_vi", "algo.iterations=5", "progress=false"]


def vi_run(folder: Path, *extra):
    return run(compose_config([*VI, *extra]), run_dir=folder)


def train(*args, cwd=REPO, check=True):
    out = subprocess.run(
        [sys.executable, str(REPO / "train.py"), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)},
    )
    if check:
        assert out.returncode == 0, out.stderr[-3000:]
    return out


def test_a_fresh_run_into_a_folder_holding_a_run_is_refused_and_overwrite_moves_it_aside(tmp_path, capsys):
    folder = tmp_path / "reach"
    vi_run(folder)
    before = (folder / "metrics.json").read_bytes()
    with pytest.raises(
        BlendError,
        match=re.escape(
            f"{folder} already holds a run (metrics.json, subpolicies.pt, composite.pt, curves.csv); a fresh run "
            f"there would mix its files with that one. Continue it with `python train.py resume={folder}`, choose "
            f"another folder (hydra.run.dir=...), or pass overwrite=true to move the old run aside to "
            f"{folder}.old-<k>"
        ),
    ):
        vi_run(folder, "seed=1")
    assert (folder / "metrics.json").read_bytes() == before  # untouched
    assert not (folder / LOCK_FILE).exists()
    capsys.readouterr()
    vi_run(folder, "seed=1", "overwrite=true")
    assert f"overwrite=true: moved the run that was in {folder} to {folder}.old-1" in capsys.readouterr().err
    assert (tmp_path / "reach.old-1" / "metrics.json").read_bytes() == before
    assert json.loads((folder / "metrics.json").read_text())["seed"] == 1
    vi_run(folder, "seed=2", "overwrite=true")
    assert json.loads((tmp_path / "reach.old-2" / "metrics.json").read_text())["seed"] == 1


def test_a_folder_locked_by_a_live_process_is_refused_a_stale_lock_is_taken_over(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (folder / LOCK_FILE).write_text(f"{holder.pid} {socket.gethostname()}\n")
        with pytest.raises(
            BlendError,
            match=rf"{folder} is in use by the run in process {holder.pid} \(lock file "
            rf"{folder / LOCK_FILE}\); wait for it to finish, stop it \(kill -TERM "
            rf"{holder.pid} checkpoints and ends it\), or choose another folder",
        ):
            vi_run(folder)
        assert not (folder / "metrics.json").exists()
    finally:
        holder.kill()
        holder.wait()
    with pytest.warns(UserWarning, match=rf"taking over the stale lock of process {holder.pid}, which no longer runs"):
        vi_run(folder)
    assert (folder / "metrics.json").is_file() and not (folder / LOCK_FILE).exists()  # released at the end


def test_a_lock_of_another_host_is_refused_naming_it(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / LOCK_FILE).write_text("4242 node17\n")
    with pytest.raises(BlendError, match=r"in use by process 4242 on host node17 .*If that process is gone, delete"):
        vi_run(folder)
    assert read_lock(folder / LOCK_FILE) == (4242, "node17")


def test_temporary_files_of_a_killed_write_are_removed_at_the_next_start(tmp_path):
    folder = tmp_path / "run"
    vi_run(folder)
    (folder / "checkpoints").mkdir()
    stale = [folder / "checkpoints" / ".ckpt_000000000100.pt.tmp-99999", folder / ".metrics.tmp-12345.json"]
    for p in stale:
        p.write_bytes(b"half a file")
    clean = clean_temporary_files  # the same function run() calls when it takes the folder
    assert sorted(clean(folder)) == sorted(stale)
    for p in stale:
        p.write_bytes(b"half a file")
    run(compose_config([*VI, f"resume={folder}"]), run_dir=tmp_path / "unused")
    assert not any(p.exists() for p in stale)


def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "hits.csv"
    with pytest.raises(OSError, match="disk gone"):
        with atomic_write(target) as tmp:
            tmp.write_text("pad,time\n")
            raise OSError("disk gone")
    assert list(tmp_path.iterdir()) == []
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        with atomic_write(target) as tmp:
            tmp.write_text("new, cut")
            raise RuntimeError
    assert target.read_text() == "old\n" and list(tmp_path.iterdir()) == [target]


def test_checkpoints_are_pruned_by_frame_number_and_later_ones_are_dropped(tmp_path):
    """A session that resumed past an unreadable newest checkpoint must not have its own new ones pruned."""
    from blend_rl.neural.envs import env_signature, make_env
    from blend_rl.neural.loop import TrainingState, make_replay_buffer
    from blend_rl.neural.losses import make_algorithm

    cfg = compose_config(["experiment=sac_gym", "algo.hidden=[8]", "checkpoint.keep=2"])
    env = make_env(cfg.env)
    sig = env_signature(env)
    env.close()
    state = TrainingState(
        algo=make_algorithm(cfg.algo, sig, torch.device("cpu")), replay_buffer=make_replay_buffer(cfg.algo)
    )
    ck = Checkpointer(tmp_path, cfg, {}, every=1000, keep=2, save_buffer=False)
    for frames in (4000, 6000, 8000):
        state.frames = frames
        ck.save(state)
    for frames in (1000, 2000, 3000):
        state.frames = frames
        ck.save(state)
        assert ck.last_path.is_file()
    assert [p.name for p in list_checkpoints(tmp_path)] == ["ckpt_000000002000.pt", "ckpt_000000003000.pt"]


def test_a_run_that_fails_after_start_up_is_marked_failed_and_the_report_skips_it(tmp_path):
    folder = tmp_path / "sweep" / "bad"
    missing = tmp_path / "nowhere"
    with pytest.raises(BlendError, match=f"sub-policy folder {missing} does not exist"):
        vi_run(folder, "shaping=value", f"shaping.subpolicies_from={missing}")
    failed = (folder / FAILED_FILE).read_text()
    assert failed.startswith(f"error: sub-policy folder {missing} does not exist")
    assert f"error: sub-policy folder {missing} does not exist" in (folder / "train.log").read_text()
    vi_run(tmp_path / "sweep" / "good")
    out = subprocess.run(
        [sys.executable, "-m", "blend_rl.report", str(tmp_path / "sweep"), "--out", str(tmp_path / "report")],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert out.returncode == 0, out.stderr[-2000:]
    text = out.stdout + out.stderr + "".join(p.read_text() for p in (tmp_path / "report").glob("*.md"))
    assert f"{folder}: failed run (error: sub-policy folder {missing} does not exist" in text
    assert f"remove it with `rm -r {folder}`" in text


@pytest.mark.slow
def test_folder_names_say_what_ran_and_train_log_holds_the_console(tmp_path):
    out = train(*VI, "seed=3", cwd=tmp_path)
    (run_dir,) = (tmp_path / "outputs" / "taxi_blend" / "taxi").iterdir()
    assert re.fullmatch(r"seed3_\d{4}-\d\d-\d\d_\d\d-\d\d-\d\d", run_dir.name)
    assert f"run folder: {run_dir}" in out.stdout
    log = (run_dir / "train.log").read_text()
    assert f"run folder: {run_dir}" in log and "soft_vi on taxi (seed 3)" in log and "value_corrected" in log
    assert sorted(p.name for p in (run_dir / ".hydra").iterdir()) == ["config.yaml", "hydra.yaml", "overrides.yaml"]
    assert not list(run_dir.glob(".hydra-pending-*"))
    train("-m", *VI, "seed=0,1", cwd=tmp_path)
    (sweep,) = (tmp_path / "multirun" / "taxi_blend").iterdir()
    assert re.fullmatch(r"\d{4}-\d\d-\d\d_\d\d-\d\d-\d\d", sweep.name)
    jobs = sorted(p.parent.name for p in sweep.glob("*/metrics.json"))
    assert len(jobs) == 2 and jobs[0].startswith("0_") and "seed=0" in jobs[0]


@pytest.mark.slow
def test_a_refused_run_leaves_no_folder_and_a_second_run_into_a_run_folder_changes_nothing(tmp_path):
    out = train("resume=" + str(tmp_path / "nope"), cwd=tmp_path, check=False)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1] == (
        f"error: resume={tmp_path / 'nope'}: no such run folder; give the "
        f"folder that train.py printed as `run folder:` "
        f"(outputs/<experiment>/<env>/seed<k>_<date>_<time>)"
    )
    assert not (tmp_path / "outputs").exists()
    folder = tmp_path / "reach"
    train(*VI, f"hydra.run.dir={folder}")
    saved = {p.name: p.read_bytes() for p in (folder / ".hydra").iterdir()}
    log = (folder / "train.log").read_text()
    out = train(*VI, "seed=5", f"hydra.run.dir={folder}", check=False)
    assert out.returncode == 2 and "already holds a run" in out.stderr
    assert {p.name: p.read_bytes() for p in (folder / ".hydra").iterdir()} == saved  # Hydra's copy did not land
    assert (folder / "train.log").read_text() == log
    assert not list(folder.glob(".hydra-pending-*"))
