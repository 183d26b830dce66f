"""The shipped default drum policy (data/drum/policy): evaluate.py plays it when no run is given, and its
validation figures repeat exactly."""

import json
from pathlib import Path

import pytest
from conftest import cli


@pytest.mark.slow
def test_evaluate_without_run_plays_the_shipped_policy(tmp_path):
    from blend_rl.drum.policy import shipped_policy_dir

    shipped = shipped_policy_dir()
    assert (shipped / "policy.pt").is_file() and (shipped / ".hydra" / "config.yaml").is_file()
    assert (shipped / "policy.pt").stat().st_size < 5_000_000  # small enough to live in the repository
    out = cli("evaluate.py", "score=[[0.0,snare,90],[0.6,tom,70],[1.2,snare,110]]", "progress=false", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    ev = json.loads((tmp_path / "outputs" / "evaluate" / "inline_0" / "eval.json").read_text())
    assert ev["source"] == "policy" and Path(ev["run"]).resolve() == shipped.resolve() and ev["n_notes"] == 3
    again = cli(
        "evaluate.py",
        "score=[[0.0,snare,90],[0.6,tom,70],[1.2,snare,110]]",
        "progress=false",
        "out=again",
        cwd=tmp_path,
    )
    assert again.returncode == 0, again.stderr[-3000:]
    hits = (tmp_path / "outputs" / "evaluate" / "inline_0" / "hits.csv").read_text()
    assert (tmp_path / "again" / "hits.csv").read_text() == hits  # seeded start posture: the same performance


@pytest.mark.slow
def test_validation_figures_repeat_for_the_same_policy():
    from omegaconf import OmegaConf

    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.policy import DrumEvaluator, shipped_policy_dir
    from blend_rl.neural.checkpoint import load_policy

    policy = load_policy(shipped_policy_dir())
    options = drumkit_options(OmegaConf.load(shipped_policy_dir() / ".hydra" / "config.yaml").env)
    first, second = DrumEvaluator(options, 2, video_s=0), DrumEvaluator(options, 2, video_s=0)
    try:
        figures = first(policy)[0]
        assert figures["timing_mean_abs_ms"] is not None
        # every evaluation, and every run's evaluator, plays each score from the same seeded start posture
        assert first(policy)[0] == figures and second(policy)[0] == figures
    finally:
        first.close()
        second.close()
