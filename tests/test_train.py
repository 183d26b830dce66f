"""End to end through the real entry point: the default experiment, run-folder contents, reuse, sweeps."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

REPO = Path(__file__).resolve().parents[1]
TINY = ["algo.steps=3000", "algo.subpolicy_steps=5000", "algo.eval_every=500"]
ALL_MODES = ["none", "value", "value_corrected", "log_policy", "q_init", "gpi_init", "q_sum", "max_q", "gpi"]


def train(*args, cwd=REPO):
    out = subprocess.run([sys.executable, "train.py", *args], cwd=cwd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("default") / "run"
    out = train(*TINY, f"hydra.run.dir={run_dir}")
    return run_dir, out


@pytest.mark.slow
def test_default_experiment_prints_folder_and_summary(default_run):
    run_dir, out = default_run
    assert f"run folder: {run_dir}" in out.stdout
    for mode in ALL_MODES:
        assert f"\n{mode} " in out.stdout
    assert "step/s" in out.stderr  # the tqdm bar


def test_run_folder_contract(default_run):
    run_dir, _ = default_run
    assert (run_dir / ".hydra" / "config.yaml").is_file()
    for name in ("metrics.json", "curves.csv", "subpolicies.pt", "composite.pt"):
        assert (run_dir / name).is_file(), name
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["algo"] == "tabular_soft_q" and metrics["env"] == "taxi"
    assert 7.0 < metrics["optimal_return"] < 9.0
    assert list(metrics["modes"]) == ALL_MODES
    for entry in metrics["modes"].values():
        assert {"steps_to_99pct", "steps_to_95pct", "auc", "final_return"} <= set(entry)
    header = (run_dir / "curves.csv").read_text().splitlines()[0]
    assert header == "mode,step,return"


def test_tensorboard_scalars_and_hparams(default_run):
    run_dir, _ = default_run
    acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for mode in ALL_MODES:
        assert f"eval/return/{mode}" in tags
    assert "time/steps_per_s" in tags and "train/sub/walls/return" in tags
    assert "shaping/potential_gap/value_corrected" in tags
    assert any(t.startswith("hparams/") for t in tags)
    steps = [e.step for e in acc.Scalars("eval/return/none")]
    assert steps[0] == 0 and steps[-1] == 3000 and len(steps) == 7


@pytest.mark.slow
def test_later_run_loads_subpolicies_by_path(default_run, tmp_path):
    run_dir, _ = default_run
    second = tmp_path / "second"
    train(
        *TINY,
        "shaping=value_corrected",
        f"shaping.subpolicies_from={run_dir}",
        f"hydra.run.dir={second}",
        "progress=false",
    )
    first_m = json.loads((run_dir / "metrics.json").read_text())
    second_m = json.loads((second / "metrics.json").read_text())
    assert second_m["subpolicies"]["source"] == str(run_dir)
    assert second_m["subpolicies"]["returns"] == first_m["subpolicies"]["returns"]
    assert list(second_m["modes"]) == ["value_corrected"]
    # same seed, same sub-policies: the composite learner repeats the first run's curve exactly
    # (None: a threshold neither run reached in the tiny budget; pytest.approx refuses None with rel=)
    first_vc, second_vc = first_m["modes"]["value_corrected"], second_m["modes"]["value_corrected"]
    assert set(second_vc) == set(first_vc)
    for key, value in first_vc.items():
        assert second_vc[key] == (value if value is None else pytest.approx(value, rel=1e-12)), key


@pytest.mark.slow
def test_soft_vi_end_to_end(tmp_path):
    train("algo=soft_vi", "algo.iterations=5", f"hydra.run.dir={tmp_path}", "progress=false")
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["algo"] == "soft_vi" and metrics["x_unit"] == "iterations"
    assert metrics["modes"]["value_corrected"]["steps_to_99pct"] == 1


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_multirun_sweeps_seeds(launcher, tmp_path):
    args = [
        "-m",
        "experiment=taxi_blend",
        "seed=0,1",
        "shaping=none,value",
        *TINY,
        "progress=false",
        f"hydra.sweep.dir={tmp_path}",
    ]
    if launcher == "joblib":
        args += ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    train(*args)
    runs = sorted(p.parent for p in tmp_path.glob("*/metrics.json"))
    assert len(runs) == 4
    seen = {
        (json.loads((r / "metrics.json").read_text())["seed"], *json.loads((r / "metrics.json").read_text())["modes"])
        for r in runs
    }
    assert seen == {(0, "none"), (1, "none"), (0, "value"), (1, "value")}


@pytest.mark.slow
def test_multirun_with_submitit_local(tmp_path):
    """The Slurm launcher's local twin (same submitit code path, processes on this machine)."""
    train(
        "-m",
        "seed=0,1",
        "shaping=none",
        *TINY,
        "progress=false",
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        f"hydra.sweep.dir={tmp_path}",
    )
    assert len(list(tmp_path.glob("*/metrics.json"))) == 2


@pytest.mark.slow
def test_slurm_launcher_config_composes():
    out = subprocess.run(
        [sys.executable, "train.py", "hydra/launcher=slurm", "--cfg", "hydra", "-p", "hydra.launcher"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "SlurmLauncher" in out.stdout and "timeout_min: 240" in out.stdout
