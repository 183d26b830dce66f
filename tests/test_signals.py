"""Signals stop the job and save: Ctrl-C like SIGTERM (exit 130, one line, no traceback; a second one exits at
once), SIGTERM in a nested blend run stops the whole job, SIGTERM in tabular taxi_blend keeps the trained
sub-policies, kill -9 leaves a stale lock that the resume takes over. Real subprocess runs of train.py."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from conftest import SUB_SAC

from blend_rl.neural.checkpoint import list_checkpoints

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
# neural: mostly collection (utd 0.1), a checkpoint every 200 frames
SUB = list(SUB_SAC)
# tabular: a sub-policy stage of a few seconds, then a short composite stage
TAXI = ["algo.steps=2000", "algo.subpolicy_steps=100000", "algo.eval_every=500", "shaping=value", "progress=false"]
TRAINING_SUBS = "training the sub-policies"  # logged (into train.log) when the sub-policy stage begins


def in_log(run_dir: Path, text: str) -> bool:
    try:
        return text in (run_dir / "train.log").read_text()
    except FileNotFoundError:
        return False


def start(run_dir: Path, *args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "train.py", *args, f"hydra.run.dir={run_dir}"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )


def wait_for(cond, proc, timeout=240):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return
        if proc.poll() is not None:
            raise AssertionError(f"ended early ({proc.returncode}): {proc.communicate()[1][-3000:]}")
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("timed out")


def finish(proc, timeout=240):
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, out, err


def test_ctrl_c_checkpoints_and_exits_130_with_one_line(tmp_path):
    run_dir = tmp_path / "run"
    proc = start(run_dir, *SUB, "algo.frames=100000")
    wait_for(lambda: bool(list_checkpoints(run_dir)), proc)
    proc.send_signal(signal.SIGINT)
    rc, out, err = finish(proc)
    assert rc == 130, err[-3000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert err.strip().splitlines()[-1] == (
        f"Ctrl-C: stopped; what was done is saved in {run_dir}; continue with `python train.py resume={run_dir}`"
    )
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "preempted"
    assert int(list_checkpoints(run_dir)[-1].name[5:17]) == metrics["frames"]
    assert "Ctrl-C: stopped" in (run_dir / "train.log").read_text()
    assert not (run_dir / ".lock").exists()
    frames = metrics["frames"]
    out = subprocess.run(
        [sys.executable, "train.py", *SUB, f"algo.frames={frames + 200}", f"resume={run_dir}"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["resumed_from"] == frames and metrics["status"] == "completed"
    assert f"run folder: {run_dir}" in out.stdout and (run_dir / ".hydra" / "resume_1" / "train.log").is_file()


def test_a_second_ctrl_c_exits_at_once(tmp_path):
    run_dir = tmp_path / "taxi"
    proc = start(run_dir, *TAXI)
    wait_for(lambda: in_log(run_dir, TRAINING_SUBS), proc)  # the sub-policy stage is under way
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    assert proc.poll() is None  # the first one waits for the sub-policy stage to end
    proc.send_signal(signal.SIGINT)
    rc, out, err = finish(proc, timeout=30)
    assert rc == 130
    assert "\nCtrl-C again: exiting at once (the last checkpoint stays)\n" in err
    assert "Traceback" not in err


def test_sigterm_in_tabular_taxi_blend_keeps_the_sub_policies_and_the_resume_reuses_them(tmp_path):
    run_dir = tmp_path / "taxi"
    proc = start(run_dir, *TAXI)
    wait_for(lambda: in_log(run_dir, TRAINING_SUBS), proc)
    proc.send_signal(signal.SIGTERM)
    rc, out, err = finish(proc)
    assert rc == 0, err[-3000:]
    assert (
        f"stopped during the sub-policies stage (sub-policies saved in {run_dir / 'subpolicies.pt'}); "
        f"continue with resume={run_dir}" in out
    )  # Hydra's console log is stdout
    assert "stopped during the sub-policies stage; its sub-policies are saved" in out
    assert (run_dir / "subpolicies.pt").is_file() and not (run_dir / "metrics.json").exists()
    saved = torch.load(run_dir / "subpolicies.pt", weights_only=True)["q"]
    out = subprocess.run(
        [sys.executable, "train.py", f"resume={run_dir}"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"resume: reusing the sub-policies this run trained ({run_dir / 'subpolicies.pt'})" in out.stdout
    assert TRAINING_SUBS not in out.stdout  # not started over
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert list(metrics["modes"]) == ["value"] and metrics["subpolicies"]["steps"] == 100000
    assert metrics["subpolicies"]["source"] == "trained"
    assert torch.equal(torch.load(run_dir / "subpolicies.pt", weights_only=True)["q"], saved)


def test_sigterm_in_a_nested_blend_run_stops_the_whole_job(tmp_path):
    run_dir = tmp_path / "blend"
    proc = start(
        run_dir,
        "experiment=taxi_blend_neural",
        "shaping.modes=[none,value]",
        "algo.hidden=[16]",
        "algo.batch_size=16",
        "algo.frames=100000",
        "algo.init_random_frames=100",
        "algo.utd_ratio=0.1",
        "algo.eval_every=1000",
        "algo.eval_episodes=1",
        "checkpoint.every=200",
        "collector.frames_per_batch=20",
        "progress=false",
    )
    first = run_dir / "subpolicies" / "walls"
    wait_for(lambda: bool(list_checkpoints(first)), proc)
    proc.send_signal(signal.SIGTERM)
    rc, out, err = finish(proc)
    assert rc == 0, err[-3000:]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "preempted" and metrics["modes"] == {}
    assert metrics["runs_status"]["subpolicies/walls"] == "preempted"
    assert {k: v for k, v in metrics["runs_status"].items() if k != "subpolicies/walls"} == {
        "subpolicies/task": "not started",
        "modes/none": "not started",
        "modes/value": "not started",
    }
    assert not (run_dir / "modes").exists() and not (run_dir / "subpolicies" / "task").exists()
    assert json.loads((first / "metrics.json").read_text())["status"] == "preempted"
    assert "stopped before the end: subpolicies/walls preempted" in out


def test_kill_9_leaves_a_stale_lock_that_the_resume_takes_over(tmp_path):
    run_dir = tmp_path / "run"
    proc = start(run_dir, *SUB, "algo.frames=100000")
    wait_for(lambda: bool(list_checkpoints(run_dir)), proc)
    pid = proc.pid
    assert (run_dir / ".lock").read_text().split()[0] == str(pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    latest = int(list_checkpoints(run_dir)[-1].name[5:17])
    out = subprocess.run(
        [sys.executable, "train.py", *SUB, f"algo.frames={latest + 100}", f"resume={run_dir}"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"{run_dir / '.lock'}: taking over the stale lock of process {pid}, which no longer runs" in out.stderr
    assert json.loads((run_dir / "metrics.json").read_text())["resumed_from"] == latest


def test_a_ctrl_c_held_over_the_start_up_is_raised_where_the_hold_ends():
    from blend_rl.cli import hold_ctrl_c, release_ctrl_c

    before = signal.getsignal(signal.SIGINT)
    hold_ctrl_c()
    try:
        os.kill(os.getpid(), signal.SIGINT)  # lands while "loading": only recorded
        time.sleep(0.05)
    except KeyboardInterrupt:
        signal.signal(signal.SIGINT, before)
        raise AssertionError("a Ctrl-C during the hold was raised at once, not held") from None
    with pytest.raises(KeyboardInterrupt):
        release_ctrl_c()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    release_ctrl_c()  # no hold on: nothing happens
    hold_ctrl_c()
    release_ctrl_c()  # a hold with no Ctrl-C ends quietly
    signal.signal(signal.SIGINT, before)


def test_ctrl_c_at_any_moment_of_start_up_ends_without_a_traceback(tmp_path):
    # imports, Hydra's composition, torch's import inside the task (a Ctrl-C there once aborted the process with
    # "terminate called ... KeyboardInterrupt", exit -6), the runner's start (or its first stage)
    for delay in (0.5, 1.0, 1.5, 2.0, 3.0):
        run_dir = tmp_path / f"taxi_{delay}"
        proc = start(run_dir, *TAXI)
        time.sleep(delay)
        if proc.poll() is not None:
            raise AssertionError(f"ended early ({proc.returncode}): {proc.communicate()[1][-3000:]}")
        proc.send_signal(signal.SIGINT)
        rc, out, err = finish(proc)
        assert rc == 130, err[-3000:]
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
        assert err.strip().splitlines()[-1].startswith("Ctrl-C: stopped")
        assert not list(run_dir.glob(".hydra-pending-*")), sorted(p.name for p in run_dir.iterdir())


def test_a_ctrl_c_before_the_run_settles_leaves_no_staging_folder(tmp_path):
    """Hydra made the run folder and its staging folder (its log handler points there), then Ctrl-C: both go."""
    import logging

    from blend_rl.cli import entry_point

    staged = tmp_path / "run" / ".hydra-pending-20261225-000000-000000"
    staged.mkdir(parents=True)
    (staged / "config.yaml").write_text("seed: 0\n")
    handler = logging.FileHandler(staged / "train.log")
    logging.getLogger().addHandler(handler)
    kept = tmp_path / "kept" / ".hydra-pending-other"  # another process's: untouched
    kept.mkdir(parents=True)

    def main():
        raise KeyboardInterrupt

    with pytest.raises(SystemExit) as exit_:
        entry_point(main, config_name="config", prog="train.py", argv=[])
    assert exit_.value.code == 130
    assert not (tmp_path / "run").exists() and kept.is_dir()
    assert handler not in logging.getLogger().handlers


def test_a_repeated_sigterm_does_not_cut_the_save_short(capsys):
    # Slurm sends SIGTERM again while a preempted job saves (GraceTime 0): only a second Ctrl-C exits at once.
    # In-process: two SIGTERMs sent back to back to a subprocess are merged by the kernel into one.
    from blend_rl.run_folder import STOP, note_stop, stop_signals

    with stop_signals():
        note_stop(signal.SIGTERM)
        note_stop(signal.SIGTERM)  # returns: the process goes on saving
        assert STOP.signum == signal.SIGTERM
    assert "\nSIGTERM again: still stopping (saving what was done)\n" in capsys.readouterr().err
