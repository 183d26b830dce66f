"""Studies as Hydra sweeps: one (seed, mode) per job, paired by seed in the report; the compare subcommand."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_report import _write_neural_run

from blend_rl import diagnostics, report

REPO = Path(__file__).resolve().parents[1]
TINY = ["algo.steps=2000", "algo.subpolicy_steps=5000", "progress=false", "logger.backends=[csv]"]


def _train(*overrides: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "train.py", *overrides], cwd=REPO, env=env, capture_output=True, text=True, timeout=600
    )


@pytest.fixture(scope="module")
def taxi_rounds(tmp_path_factory) -> tuple[Path, Path]:
    """``(sweep, joint)``: seeds 0, 1 x modes none, value as four single-mode jobs of one Hydra sweep, and the same
    seeds as two jobs running both modes each."""
    root = tmp_path_factory.mktemp("taxi_sweep")
    sweep, joint = root / "sweep", root / "joint"
    done = _train("-m", "seed=0,1", "shaping=none,value", *TINY, f"hydra.sweep.dir={sweep}")
    assert done.returncode == 0, done.stderr[-2000:]
    done = _train("-m", "seed=0,1", "shaping.modes=[none,value]", *TINY, f"hydra.sweep.dir={joint}")
    assert done.returncode == 0, done.stderr[-2000:]
    return sweep, joint


def _approx(x):
    """``x`` with every float (also inside dicts, lists, tuples) compared to 1e-12 relative."""
    if isinstance(x, dict):
        return {k: _approx(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_approx(v) for v in x)
    if isinstance(x, float) and np.isfinite(x):
        return pytest.approx(x, rel=1e-12, abs=0)
    return x


def _strip(md: str) -> list[str]:
    """report.md without the lines that name folders (they differ between the two layouts by construction)."""
    return [line for line in md.splitlines() if not line.startswith(("Source:", "- seeds:", "*Policy map"))]


@pytest.mark.slow
def test_single_mode_jobs_pair_by_seed_like_a_multi_mode_job(taxi_rounds, tmp_path):
    sweep, joint = taxi_rounds
    runs = report.collect_runs(sweep)
    assert sorted((r.seed, tuple(r.modes)) for r in runs) == [
        (0, ("none",)),
        (0, ("value",)),
        (1, ("none",)),
        (1, ("value",)),
    ]
    (g,), (h,) = report.aggregate(runs, sweep), report.aggregate(report.collect_runs(joint), joint)
    assert (g["n_runs"], g["n_rows"], h["n_runs"], h["n_rows"]) == (4, 2, 2, 2)
    assert [sorted(w["modes"]) for w in g["rows"]] == [["none", "value"]] * 2
    # the same learners (a seed's draws do not depend on its batch-mates); batched float sums may differ in the
    # last bits
    assert _approx(g["stats"]) == h["stats"] and _approx(g["to_none_final"]) == h["to_none_final"]
    assert _approx(g["ratios"]) == h["ratios"] and set(g["ratios"]["steps_to_99pct"]) == {"value"}
    for mode in ("none", "value"):
        assert np.allclose(g["curves"][mode]["runs"], h["curves"][mode]["runs"], rtol=1e-12, atol=0)
    assert g["subpolicies"]["names"] == h["subpolicies"]["names"] == ["walls", "task"]
    a = report.write_report(sweep, tmp_path / "a").read_text()
    b = report.write_report(joint, tmp_path / "b").read_text()
    assert _strip(a) == _strip(b)
    assert "- seeds: **2** (0, 1) (4 run folders, paired by seed)" in a and "- seeds: **2** (0, 1)\n" in b
    # the same jobs in two folders (a later sweep of one mode beside the first), read together
    for job in sweep.iterdir():
        if job.is_dir():
            shutil.copytree(job, tmp_path / ("later" if job.name.endswith("shaping=value") else "first") / job.name)
    with contextlib.redirect_stdout(io.StringIO()):
        assert report.main([str(tmp_path / "first"), str(tmp_path / "later"), "--out", str(tmp_path / "c")]) == 0
    c = (tmp_path / "c" / "report.md").read_text()
    assert _strip(c) == _strip(b) and f"Source: `{tmp_path / 'first'}, {tmp_path / 'later'}`: 4 run(s)" in c


@pytest.mark.slow
def test_compare_subcommand_on_two_taxi_rounds(taxi_rounds, capsys):
    sweep, joint = taxi_rounds
    assert report.main(["compare", str(sweep), str(joint), "--mode", "value", "--labels", "sweep", "joint"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"seeds [0, 1]; value learners; A = sweep: {sweep}; B = joint: {joint}")
    assert "final return, B - A: +0.000 [+0.000, +0.000]" in out  # the same learners, run in the two layouts
    assert "99 % (steps): A never, never | B never, never" in out


def _f1_round(root: Path, f1: dict, mode: str = "none") -> None:
    for seed, values in f1.items():
        _write_neural_run(root / f"{seed}_seed={seed}", seed=seed, mode=mode, returns=[-9, -8, -7, -6, -5], f1=values)


def test_compare_drum_rounds_paired_per_seed(tmp_path, capsys):
    # F1 at 2k, 4k, ..., 10k frames; round B lacks seed 2 (left out) and reaches 0.7 sooner in both seeds
    _f1_round(
        tmp_path / "a", {0: [0.5, 0.6, 0.72, 0.85, 0.91], 1: [0.4, 0.5, 0.6, 0.71, 0.8], 2: [0.1, 0.2, 0.3, 0.4, 0.5]}
    )
    _f1_round(tmp_path / "b", {0: [0.6, 0.75, 0.9, 0.92, 0.95], 1: [0.7, 0.8, 0.8, 0.85, 0.88]})
    text = report.compare_rounds(tmp_path / "a", tmp_path / "b", labels=("old", "new"), f1_levels=(0.7, 0.9))
    lines = text.splitlines()
    assert lines[0].startswith("seeds [0, 1]; none learners; A = old:")
    assert "old: F1 at the first evaluation 0.450 (0.50, 0.40) | final 0.855 (0.91, 0.80)" in lines[1]
    assert "new: F1 at the first evaluation 0.650 (0.60, 0.70) | final 0.915 (0.95, 0.88)" in lines[2]
    assert "final F1, B - A: +0.060 [" in text
    assert "F1 at each evaluation, B - A: 1: +0.225 [" in text  # (0.75 - 0.6 + 0.8 - 0.5) / 2
    # frames to F1 0.7: A 6k, 8k; B 4k, 2k -> ratio of means 6k / 14k
    assert "F1 0.7 (frames): A 6,000, 8,000 | B 4,000, 2,000 | ratio B/A 0.43 [" in text
    assert "F1 0.9 (frames): A 10,000, never | B 6,000, never" in text
    assert report.main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--f1-levels", "0.7"]) == 0
    assert "F1 0.7 (frames)" in capsys.readouterr().out


def test_compare_refuses_rounds_without_the_mode_or_a_shared_seed(tmp_path, capsys):
    _f1_round(tmp_path / "a", {0: [0.1, 0.2, 0.3, 0.4, 0.5]})
    _f1_round(tmp_path / "b", {1: [0.1, 0.2, 0.3, 0.4, 0.5]})
    assert report.main(["compare", str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    assert "share no seed of 'none'; run the same seeds in both" in capsys.readouterr().err
    assert report.main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--mode", "value"]) == 2
    assert "holds no finished 'value' learner" in capsys.readouterr().err


def test_report_root_usage_still_works(tmp_path):
    _f1_round(tmp_path / "a", {0: [0.1, 0.2, 0.3, 0.4, 0.5]})
    with contextlib.redirect_stdout(io.StringIO()):
        assert report.main([str(tmp_path / "a"), "--out", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "report.md").is_file()


NEURAL = [
    "experiment=taxi_blend_neural",
    "algo.hidden=[16]",
    "algo.batch_size=16",
    "algo.frames=80",
    "algo.init_random_frames=40",
    "algo.eval_every=40",
    "algo.eval_episodes=1",
    "algo.log_every=40",
    "env.time_limit=30",
    "checkpoint.every=40",
    "collector.frames_per_batch=20",
    "progress=false",
]


@pytest.mark.slow
def test_neural_study_as_two_sweeps(tmp_path):
    """The recipe of studies/*/README.md: stage 1 trains the sub-policies (one job per sub-reward), stage 2 one
    composite learner per (seed, mode) reusing them by path; the report pairs stage 2's jobs by seed."""
    stage1, stage2 = tmp_path / "stage1", tmp_path / "stage2"
    done = _train(
        "-m",
        *NEURAL,
        "runner=neural",
        "shaping.modes=[none]",
        "algo.frames=60",
        "env.subreward=walls,task",
        f"hydra.sweep.dir={stage1}",
        "hydra.sweep.subdir=subpolicies/${env.subreward}",
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert sorted(p.name for p in (stage1 / "subpolicies").iterdir()) == ["task", "walls"]
    done = _train(
        "-m",
        *NEURAL,
        "seed=0,1",
        "shaping.modes=[none],[value]",
        f"shaping.subpolicies_from={stage1}",
        f"hydra.sweep.dir={stage2}",
        "hydra.sweep.subdir=seed${seed}_${shaping.modes.0}",
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert sorted(p.name for p in stage2.iterdir() if p.is_dir()) == [
        "seed0_none",
        "seed0_value",
        "seed1_none",
        "seed1_value",
    ]
    assert not (stage2 / "seed0_value" / "subpolicies").exists()  # reused from stage 1, not trained again
    (g,) = report.aggregate(report.collect_runs(stage2), stage2)
    assert (g["n_runs"], g["n_rows"]) == (4, 2) and [sorted(w["modes"]) for w in g["rows"]] == [["none", "value"]] * 2
    assert g["to_none_final"]["value"]["seeds"] == [0, 1] and "ratio" in g["to_none_final"]["value"]
    cost = g["subpolicy_cost"]
    assert cost["known"] and cost["total"] == 120 and {f["name"] for f in cost["folders"]} == {"walls", "task"}
    learners = diagnostics.study_learners(stage2)
    assert learners["value"] == {s: stage2 / f"seed{s}_value" / "modes" / "value" for s in (0, 1)}
