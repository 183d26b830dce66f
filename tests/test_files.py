"""Full and read-only disks: one line naming the path and the cause, no partial files, what was saved stays usable.

The disk is a small tmpfs (``mount -t tmpfs``, which needs root); where one cannot be mounted the tests skip and
say why. Subprocess runs of train.py (marked slow) and the writers themselves (fast)."""

import contextlib
import errno
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import torch

from blend_rl.envs.drumkit.hits import Hit, write_hits_csv
from blend_rl.neural.checkpoint import atomic_save, list_checkpoints
from blend_rl.run_folder import atomic_torch_save, atomic_write, atomic_write_json, disk_error_line

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
FULL = os.strerror(errno.ENOSPC)  # "No space left on device"
READ_ONLY = os.strerror(errno.EROFS)  # "Read-only file system"
TAXI = ["algo.steps=2000", "algo.subpolicy_steps=2000", "algo.eval_every=500", "shaping=value", "progress=false"]
SUB = [
    "experiment=sac_gym",
    "algo.hidden=[16,16]",
    "algo.batch_size=16",
    "algo.init_random_frames=100",
    "algo.utd_ratio=0.1",
    "algo.eval_every=1000",
    "algo.eval_episodes=1",
    "env.time_limit=50",
    "checkpoint.every=200",
    "collector.frames_per_batch=20",
    "progress=false",
]


def _mount_problem() -> str | None:
    d = tempfile.mkdtemp()
    try:
        out = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4k", "tmpfs", d], capture_output=True, text=True)
        if out.returncode != 0:
            return (out.stderr or out.stdout).strip() or f"mount exited {out.returncode}"
        subprocess.run(["umount", d], check=True)
        return None
    except OSError as exc:  # no mount command
        return str(exc)
    finally:
        os.rmdir(d)


MOUNT_PROBLEM = _mount_problem()
needs_tmpfs = pytest.mark.skipif(
    MOUNT_PROBLEM is not None,
    reason=f"cannot mount a small tmpfs here ({MOUNT_PROBLEM}); the disk-full and "
    f"read-only tests need one (run them as root)",
)


@contextlib.contextmanager
def tmpfs(size: str, *, read_only: bool = False):
    d = Path(tempfile.mkdtemp())
    opts = f"size={size}" + (",ro" if read_only else "")
    subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(d)], check=True)
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)
        d.rmdir()


def fill(d: Path) -> None:
    """Fill the tmpfs ``d`` up to the last byte."""
    with open(d / "filler", "wb", buffering=0) as f, contextlib.suppress(OSError):
        while True:
            f.write(b"\0" * 1024)


def files_below(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())


def train(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "train.py", *args], cwd=REPO, capture_output=True, text=True, timeout=timeout, env=ENV
    )


# -------------------------------------------------------------------------------------------------- the writers


@needs_tmpfs
def test_torch_saves_on_a_full_disk_raise_the_disk_error_naming_the_file_and_leave_nothing():
    big = {"x": torch.zeros(100_000)}  # 400 kB into 64 kB
    with tmpfs("64k") as d:
        for save, path in ((atomic_torch_save, d / "subpolicies.pt"), (atomic_save, d / "ckpt_000000000200.pt")):
            with pytest.raises(OSError) as info:
                save(big, path)
            assert info.value.errno == errno.ENOSPC  # not torch's "unexpected pos" RuntimeError
            assert disk_error_line(info.value) == f"cannot write {path}: {FULL}"
            assert files_below(d) == []


@needs_tmpfs
def test_result_files_are_whole_or_absent_on_a_full_disk():
    with tmpfs("64k") as d:
        fill(d)
        hits = [Hit(0.1 * i, "snare", 64, 1.0) for i in range(100)]
        with pytest.raises(OSError) as info, atomic_write(d / "hits.csv") as tmp:
            write_hits_csv(tmp, hits)
        assert disk_error_line(info.value) == f"cannot write {d / 'hits.csv'}: {FULL}"
        with pytest.raises(OSError) as info:
            atomic_write_json(d / "metrics.json", {"x": list(range(1000))})
        assert disk_error_line(info.value) == f"cannot write {d / 'metrics.json'}: {FULL}"
        assert files_below(d) == ["filler"]  # no 0-byte hits.csv, no half metrics.json, no temporaries


@needs_tmpfs
def test_ffmpeg_failing_on_a_full_disk_is_an_error_and_leaves_no_cut_mp4():
    from blend_rl.video import write_video

    frames = [np.random.default_rng(i).integers(0, 255, (120, 160, 3), dtype=np.uint8) for i in range(50)]
    with tmpfs("32k") as d:
        with pytest.raises(OSError) as info, atomic_write(d / "performance.mp4") as tmp:
            write_video(tmp, frames, 25, np.zeros(22050), 22050)
        assert disk_error_line(info.value) == f"cannot write {d / 'performance.mp4'}: {FULL}"
        assert files_below(d) == []


def test_ffmpeg_failing_otherwise_raises_its_message(tmp_path):
    from blend_rl.video import write_video

    with pytest.raises(RuntimeError, match=r"ffmpeg failed writing .*nowhere.*\(exit status \d+\): "):
        write_video(tmp_path / "no" / "such" / "folder" / "nowhere.mp4", [np.zeros((8, 8, 3), np.uint8)], 25)


# ------------------------------------------------------------------------------------------------- whole runs


@pytest.mark.slow
@needs_tmpfs
def test_a_read_only_folder_is_refused_in_one_line_before_anything_runs():
    with tmpfs("1m", read_only=True) as d:
        out = train(*TAXI, f"hydra.run.dir={d / 'run'}")
        assert out.returncode == 2, out.stderr[-3000:]
        assert out.stderr.strip().splitlines() == [
            f"error: cannot write {d / 'run'}: {READ_ONLY} (choose another folder: hydra.run.dir=...)"
        ]
        assert files_below(d) == []
        out = train(
            "-m", "algo=soft_vi", "algo.iterations=3", "progress=false", "seed=0,1", f"hydra.sweep.dir={d / 'sweep'}"
        )
        assert out.returncode == 2, out.stderr[-3000:]
        assert out.stderr.strip().splitlines() == [
            f"error: cannot write {d / 'sweep'}: {READ_ONLY} (choose another folder: hydra.sweep.dir=...)"
        ]


@pytest.mark.slow
@needs_tmpfs
def test_a_full_disk_at_start_is_refused_in_one_line_and_leaves_nothing():
    with tmpfs("64k") as d:
        fill(d)
        out = train(*TAXI, f"hydra.run.dir={d / 'run'}")
        assert out.returncode == 2, out.stderr[-3000:]
        assert out.stderr.strip().splitlines() == [
            f"error: cannot write {d / 'run'}: {FULL} (free some space, or choose another folder: hydra.run.dir=...)"
        ]
        assert files_below(d) == ["filler"]


@pytest.mark.slow
@needs_tmpfs
def test_a_disk_that_fills_during_a_tabular_run_ends_it_in_one_line_without_partial_files():
    with tmpfs("64k") as d:  # room for Hydra's files and the log, not for subpolicies.pt (74 kB)
        run_dir = d / "run"
        out = train(*TAXI, f"hydra.run.dir={run_dir}")
        assert out.returncode == 2, out.stderr[-3000:]
        assert "Traceback" not in out.stderr
        assert out.stderr.strip().splitlines()[-1] == f"error: cannot write {run_dir / 'subpolicies.pt'}: {FULL}"
        left = files_below(run_dir)
        assert not any(".tmp-" in name for name in left), left
        assert not {"subpolicies.pt", "metrics.json", "curves.csv", "composite.pt"} & set(left)
        assert not (run_dir / ".lock").exists()


@pytest.mark.slow
@needs_tmpfs
def test_a_disk_that_fills_during_a_neural_run_keeps_the_last_checkpoint_and_the_run_resumes():
    with tmpfs("96k") as d:  # the first checkpoint (~67 kB) fits, the second does not
        run_dir = d / "run"
        out = train(*SUB, "algo.frames=2000", f"hydra.run.dir={run_dir}")
        assert out.returncode == 2, out.stderr[-3000:]
        assert "Traceback" not in out.stderr
        last = out.stderr.strip().splitlines()[-1]
        assert last.startswith(f"error: cannot write {run_dir / 'checkpoints'}/ckpt_") and last.endswith(FULL), last
        assert not any(".tmp-" in name for name in files_below(run_dir))
        kept = list_checkpoints(run_dir)
        assert kept and torch.load(kept[-1], weights_only=True)["frames"] == int(kept[-1].name[5:17])
        subprocess.run(["mount", "-o", "remount,size=4m", str(d)], check=True)  # space freed
        out = train(*SUB, "algo.frames=600", f"resume={run_dir}")
        assert out.returncode == 0, out.stderr[-3000:]
        metrics = json.loads((run_dir / "metrics.json").read_text())
        assert metrics["resumed_from"] == int(kept[-1].name[5:17]) and metrics["status"] == "completed"
        # the session's Hydra files moved across file systems (from ./outputs/ into the tmpfs)
        assert (run_dir / ".hydra" / "resume_1" / "config.yaml").is_file()


@needs_tmpfs
def test_the_report_on_a_full_disk_says_so_in_one_line_and_leaves_no_cut_file(tmp_path, capsys):
    from blend_rl.report import main
    from blend_rl.run import run
    from tests.conftest import compose_config

    run(compose_config(["algo=soft_vi", "algo.iterations=5", "progress=false"]), run_dir=tmp_path / "run")
    with tmpfs("64k") as d:
        fill(d)
        assert main([str(tmp_path), "--out", str(d)]) == 2
        line = capsys.readouterr().err.strip().splitlines()[-1]
        assert line.startswith(f"error: cannot write {d}/") and line.endswith(f": {FULL}"), line
        assert files_below(d) == ["filler"]
