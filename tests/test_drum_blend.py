"""experiment=drum_blend: per-pad sub-skills (each from its own demonstrations), then the composite under every
shaping mode, and the report on it; a missing sub-skill demonstration file is refused before training."""

import json

import pytest
from conftest import DRUM_DEMOS as DEMOS
from conftest import TINY_DRUM as TINY
from conftest import cli


@pytest.mark.slow
def test_drum_blend_trains_subskills_then_every_mode(tmp_path):
    from blend_rl.drum.planner_demonstrations import load_demos, save_demos

    # each pad's sub-policy imitates its own file (algo.subpolicy_demos=<prefix>): here the tom's holds 2 scores
    demos = load_demos(DEMOS)
    save_demos(tmp_path / "pd_snare.npz", demos)
    save_demos(tmp_path / "pd_tom.npz", {**demos, "scores": demos["scores"][:2], "actions": demos["actions"][:2]})
    run_dir = tmp_path / "blend"
    out = cli(
        "train.py",
        "experiment=drum_blend",
        *TINY,
        "env.eval_video_s=0",
        "shaping.modes=[none,value,q_sum]",
        f"algo.subpolicy_demos={tmp_path / 'pd'}",
        f"hydra.run.dir={run_dir}",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    used = {
        name: json.loads((run_dir / "subpolicies" / name / "metrics.json").read_text())["demos"]
        for name in ("snare", "tom")
    }
    assert [used[n]["file"] for n in ("snare", "tom")] == [str(tmp_path / f"pd_{n}.npz") for n in ("snare", "tom")]
    assert used["tom"]["transitions"] < used["snare"]["transitions"]  # 2 performances against 8 (algo.demo_limit)
    composite = json.loads((run_dir / "modes" / "none" / "metrics.json").read_text())["demos"]
    assert composite["file"] == "data/drum/planner_demos.npz" and composite["pretrain_updates"] == 20
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["subpolicies"]["names"] == ["snare", "tom"]
    assert set(metrics["modes"]) == {"none", "value", "q_sum"}
    for mode, entry in metrics["modes"].items():
        assert "final_f1" in entry and "frames_to_f1_0.9" in entry, mode
    sub = json.loads((run_dir / "subpolicies" / "snare" / "metrics.json").read_text())
    assert sub["subreward"] == "snare"
    assert "frames to F1 0.9" in out.stdout
    from blend_rl.report import main as report_main

    report_main([str(run_dir), "--out", str(tmp_path / "report")])
    text = (tmp_path / "report" / "report.md").read_text()
    assert "Frames to reach validation onset F1" in text and "| F1 0.9 | `value` |" in text


@pytest.mark.slow
def test_drum_blend_refuses_missing_subskill_demos_before_training(tmp_path):
    out = cli(
        "train.py",
        "experiment=drum_blend",
        *TINY,
        "shaping.modes=[value]",
        f"algo.subpolicy_demos={tmp_path / 'none'}",
        f"hydra.run.dir={tmp_path / 'run'}",
    )
    assert out.returncode == 2 and not (tmp_path / "run" / "subpolicies").exists()
    assert f"no demonstration file ['{tmp_path / 'none'}_snare.npz', '{tmp_path / 'none'}_tom.npz']" in out.stderr
    assert "python -m blend_rl.drum.planner_demonstrations --play-pads snare" in out.stderr
