"""Tests for blend_rl.report: statistics helpers, reading real run folders, report.md, PNGs, CLI exit codes."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from blend_rl import report
from blend_rl.run import run
from blend_rl.schema import register_configs

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ALL_MODES = ("none", "value", "value_corrected", "log_policy", "q_init", "gpi_init", "q_sum", "max_q", "gpi")


def _compose(overrides):
    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


@pytest.fixture(scope="module")
def multirun(tmp_path_factory) -> Path:
    """A folder mixing two groups: 3 seeds of tabular_soft_q on taxi (tiny budget) and 1 seed of soft_vi."""
    root = tmp_path_factory.mktemp("multirun")
    common = ["progress=false", "logger.backends=[csv]"]
    for seed in range(3):
        cfg = _compose(["algo.steps=5000", "algo.subpolicy_steps=20000", f"seed={seed}", *common])
        run(cfg, run_dir=root / "q" / f"{seed}")
    cfg = _compose(["algo=soft_vi", "algo.iterations=20", "seed=0", *common])
    run(cfg, run_dir=root / "vi" / "0")
    return root


@pytest.fixture(scope="module")
def written(multirun, tmp_path_factory):
    """``(report.md path, stdout of main)`` for the report of ``multirun`` written to a separate folder."""
    out = tmp_path_factory.mktemp("report_out")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert report.main([str(multirun), "--out", str(out)]) == 0
    return out / "report.md", buf.getvalue()


def _group_section(md: str, algo: str, env: str = "taxi") -> str:
    start = md.index(f"## `{algo}` on `{env}`")
    nxt = md.find("\n## ", start + 1)
    return md[start:] if nxt < 0 else md[start:nxt]


def _row(section: str, mode: str, table_start: str) -> list[str]:
    table = section[section.index(table_start) :]
    for line in table.splitlines():
        if line.startswith(f"| `{mode}`"):
            return [c.strip() for c in line.strip().strip("|").split("|")]
    raise AssertionError(f"no row for {mode}")


# ---------------------------------------------------------------------------------------------------- helpers


def test_iqm_on_known_numbers():
    assert report.iqm([1, 2, 3, 4, 5, 6, 7, 8]) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert report.iqm([0, 0, 1, 1, 2, 2, 1000, 1000]) == pytest.approx(1.5)  # 2 trimmed at each end
    assert report.iqm([1, 2, 9]) == pytest.approx(4.0)  # < 4 samples: nothing trimmed, the mean


def test_bootstrap_ci_known_cases():
    x = np.arange(1.0, 9.0)
    lo, hi = report.bootstrap_ci(x)
    assert 1 <= lo < x.mean() < hi <= 8
    assert report.bootstrap_ci(x) == (lo, hi)  # fixed seed: reproducible
    assert report.bootstrap_ci(np.full(5, 3.0)) == (3.0, 3.0)  # degenerate: a point
    assert all(math.isnan(v) for v in report.bootstrap_ci(np.array([2.0])))  # one seed: no CI
    b = np.array([1.0, 2.0, 5.0, 7.0])
    assert report.bootstrap_ci((2 * b, b), report._ratio_stat, paired=True) == pytest.approx((2.0, 2.0))
    lo_i, hi_i = report.bootstrap_ci(x, report._iqm_stat)
    assert lo_i <= report.iqm(x) <= hi_i


def test_summarize_values_censors_never_reached():
    s = report.summarize_values([100, 200, None, 300], budgets=[1000] * 4)
    assert s["n"] == 4 and s["n_reached"] == 3
    assert s["mean"] == pytest.approx(400.0) and s["mean_bound"]  # (100+200+1000+300)/4, a lower bound
    assert s["iqm"] == pytest.approx(250.0) and not s["iqm_bound"]  # the censored seed is trimmed: exact
    s = report.summarize_values([None, None, 5, 6], budgets=[10] * 4)
    assert s["iqm_bound"] and s["n_reached"] == 2
    s = report.summarize_values([7])
    assert s["mean"] == 7 and all(math.isnan(v) for v in s["mean_ci"])


def test_paired_ratio_kinds_and_verdicts():
    budget = [100] * 5
    r = report.paired_ratio([10, 20, 10, 20, 15], [40, 60, 50, 50, 45], budget, budget)
    assert r["kind"] == "exact" and r["ratio"] == pytest.approx(75 / 245)
    assert r["excludes_one"] and r["verdict"] == "faster" and r["per_seed"]["faster"] == 5
    r = report.paired_ratio([40, 60, 50, 50, 45], [10, 20, 10, 20, 15], budget, budget)
    assert r["excludes_one"] and r["verdict"] == "slower"
    r = report.paired_ratio([10, 60, 30, 50, 45], [40, 20, 50, 30, 40], budget, budget)
    assert r["excludes_one"] is False and r["verdict"] == "no clear difference"
    r = report.paired_ratio([None, None, 90, None, None], [40, 60, 50, 50, 45], budget, budget)
    assert r["kind"] == "lower" and r["verdict"] == "slower"  # censoring only makes the mode look faster
    r = report.paired_ratio([10, 20, 30, 40, 20], [None, 60, None, 50, 60], budget, budget)
    assert r["kind"] == "upper" and r["verdict"] == "faster"
    assert r["per_seed"] == {"faster": 5, "slower": 0, "tie": 0, "unknown": 0}
    r = report.paired_ratio([None] * 5, [None] * 5, budget, budget)
    assert r["kind"] == "unknown" and r["verdict"].startswith("no information")
    r = report.paired_ratio([10], [20], [100], [100])
    assert r["ratio"] == pytest.approx(0.5) and r["excludes_one"] is None and "no CI" in r["verdict"]


def test_no_verdict_from_fewer_than_five_paired_seeds():
    """Four seeds that would be a clear "faster" with five: the ratio and its CI stay, the verdict does not."""
    assert report.MIN_VERDICT_SEEDS == 5
    budget = [100] * 4
    r = report.paired_ratio([10, 20, 10, 20], [40, 60, 50, 50], budget, budget)
    assert r["ratio"] == pytest.approx(60 / 200) and r["ci"][1] < 1  # the CI alone would exclude 1
    assert r["excludes_one"] is None and r["per_seed"]["faster"] == 4
    assert r["verdict"] == "too few seeds for a verdict: 4 paired seeds (at least 5 needed)"
    assert "faster" not in r["verdict"] and "slower" not in r["verdict"]
    cells = report._ratio_cells(r)
    assert "| n/a |" in cells and cells.rstrip(" |").endswith("(at least 5 needed)")
    r = report.paired_ratio([None, None, 90, None], [40, 60, 50, 50], budget, budget)
    assert r["kind"] == "lower" and r["verdict"].startswith("too few seeds for a verdict: 4 paired seeds")


def test_map_walls_agree_with_the_exact_model():
    from blend_rl.envs.taxi import build_taxi_model, decode_state

    model = build_taxi_model(1.0)
    hits = (model.terms["wall"][:, :4, 0] != 0).numpy()
    from_model = {(*decode_state(s)[:2], a) for s, a in zip(*np.nonzero(hits), strict=True)}
    assert report._map_walls() == from_model


# ---------------------------------------------------------------------------------------------------- real runs


@pytest.mark.slow
def test_collect_and_aggregate_groups(multirun):
    runs = report.collect_runs(multirun)
    assert [(r.algo, r.seed) for r in runs] == [("soft_vi", 0)] + [("tabular_soft_q", s) for s in range(3)]
    groups = report.aggregate(runs)
    assert [(g["algo"], g["env"], g["n_seeds"]) for g in groups] == [
        ("soft_vi", "taxi", 1),
        ("tabular_soft_q", "taxi", 3),
    ]
    q = groups[1]
    assert q["modes"] == list(ALL_MODES)
    assert set(q["ratios"]["steps_to_99pct"]) == set(ALL_MODES) - {"none"}
    assert q["best_blend"] in ("value", "value_corrected", "log_policy")
    assert q["curves"]["none"]["runs"].shape[0] == 3
    auc = [r.modes["none"]["auc"] for r in runs[1:]]
    assert q["stats"]["none"]["auc"]["mean"] == pytest.approx(np.mean(auc))


@pytest.mark.slow
def test_report_contents_and_stdout(written, multirun):
    path, stdout = written
    md = path.read_text()
    assert stdout.strip() == md.strip()
    for mode in ALL_MODES:
        assert f"`{mode}`" in md
    assert "## `tabular_soft_q` on `taxi`" in md and "## `soft_vi` on `taxi`" in md
    assert "### Ratio of steps-to-threshold to `none` (paired per seed)" in md
    assert "CI excludes 1?" in md
    assert "best blending mode" in md
    assert "IQM" in md and "bootstrap" in md
    q = _group_section(md, "tabular_soft_q")
    assert "seeds: **3**" in q and "optimal return: **7.930**" in q
    row = _row(q, "none", "### Per-mode results")
    assert len(row) == 11 and re.search(r"\[.+, .+\]", row[7])  # AUC mean with a CI
    for name in (
        "curves_tabular_soft_q_taxi.png",
        "policy_map_tabular_soft_q_taxi.png",
        "curves_soft_vi_taxi.png",
        "policy_map_soft_vi_taxi.png",
    ):
        assert f"]({name})" in md


def test_single_seed_group_has_no_cis(written):
    md = written[0].read_text()
    vi = _group_section(md, "soft_vi")
    assert "seeds: **1**" in vi
    row = _row(vi, "none", "### Per-mode results")
    assert not any("[" in cell for cell in row[2:])  # numbers, no intervals
    assert row[1] in ("0/1", "1/1")


def test_never_reached_is_reported_as_censored(written, multirun):
    md = written[0].read_text()
    q = _group_section(md, "tabular_soft_q")
    runs = [r for r in report.collect_runs(multirun) if r.algo == "tabular_soft_q"]
    censored = [
        (m, k)
        for m in ALL_MODES
        for k in ("steps_to_99pct", "steps_to_95pct")
        if any(r.modes[m][k] is None for r in runs)
    ]
    assert censored, "5000 steps should leave some threshold unreached"
    for mode, key in censored:
        n_reached = sum(r.modes[mode][key] is not None for r in runs)
        row = _row(q, mode, "### Per-mode results")
        reached, mean = (row[1], row[2]) if key == "steps_to_99pct" else (row[4], row[5])
        assert reached == f"{n_reached}/3"
        assert mean.startswith("≥") and mean.lstrip("≥").split(" ")[0] != "–"
        per_seed = _row(q, mode, "Per-seed steps")[1 if key == "steps_to_99pct" else 2]
        assert per_seed.count("never") == 3 - n_reached
    assert "censored" in q


def test_pngs_are_valid(written):
    import matplotlib.image as mpimg

    out = written[0].parent
    names = [
        "curves_tabular_soft_q_taxi.png",
        "policy_map_tabular_soft_q_taxi.png",
        "curves_soft_vi_taxi.png",
        "policy_map_soft_vi_taxi.png",
    ]
    for name in names:
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5000
        img = mpimg.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400


def test_default_out_is_the_root_and_passenger_option(multirun, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(multirun / "vi", root / "vi")
    assert report.main([str(root), "--passenger", "taxi", "--destination", "G"]) == 0
    assert (root / "report.md").is_file() and (root / "policy_map_soft_vi_taxi.png").is_file()
    assert "passenger in the taxi, destination G" in (root / "report.md").read_text()


def test_unreadable_run_is_listed_not_dropped(multirun, tmp_path):
    root = tmp_path / "mixed"
    shutil.copytree(multirun / "vi", root / "vi")
    (root / "broken").mkdir()
    (root / "broken" / "metrics.json").write_text("{not json")
    md = report.write_report(root).read_text()
    assert "Problems while reading runs" in md and "broken" in md


def test_no_runs_exit_code_2(tmp_path, capsys):
    assert report.main([str(tmp_path)]) == 2
    assert "no metrics.json found" in capsys.readouterr().err
    assert report.main([str(tmp_path / "missing")]) == 2
    with pytest.raises(report.NoRunsError):
        report.write_report(tmp_path)


@pytest.mark.slow
def test_module_cli_exit_code(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "blend_rl.report", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2
    assert "no metrics.json found anywhere below" in proc.stderr


def test_passenger_equal_to_destination_is_an_input_error(multirun, tmp_path, capsys):
    assert report.main([str(multirun / "vi"), "--out", str(tmp_path), "--passenger", "B", "--destination", "B"]) == 2
    assert "pick a different destination" in capsys.readouterr().err


def test_metrics_contract_fields_survive(multirun):
    data = json.loads((multirun / "q" / "0" / "metrics.json").read_text())
    run_ = report.collect_runs(multirun / "q" / "0")[0]
    assert run_.budget == data["budget"] == 5000 and run_.x_unit == "steps"
    assert set(run_.curves) == set(data["modes"])


# ---------------------------------------------------------------------------------------------------- neural runs
# Fake but format-exact neural run folders (blend_rl/experiments/neural.py): one folder per (seed, mode), metrics.json
# with optimal_return null and x_unit frames, curves.csv `mode,frame,return`, .hydra/config.yaml.

NEURAL_FRAMES, NEURAL_EVAL_EVERY, SUB_FRAMES = 10_000, 2_000, 50_000
NEURAL_CURVES = {  # (seed, mode) -> eval returns at frames 2000, 4000, ..., 10000
    (0, "none"): [-100, -80, -60, -50, -40],  # final -40, first reached at 10000
    (1, "none"): [-100, -70, -45, -60, -45],  # final -45, first reached at 6000
    (2, "none"): [-100, -90, -70, -55, -42],  # final -42, first reached at 10000
    (0, "value"): [-90, -40, -35, -30, -30],  # reaches -40 at 4000
    (1, "value"): [-80, -44, -40, -38, -36],  # reaches -45 at 4000
    (2, "value"): [-95, -85, -75, -60, -50],  # never reaches -42: censored at the budget (10000)
}


def _write_neural_run(
    run_dir: Path,
    *,
    seed: int,
    mode: str,
    returns,
    subpolicies=None,
    subreward=None,
    frames: int = NEURAL_FRAMES,
    f1=None,
) -> None:
    import yaml

    from blend_rl.curves import auc

    run_dir.mkdir(parents=True)
    step = frames // len(returns)
    evals = [
        {"frames": step * (i + 1), "return": float(r), "return_full": float(r) - 1.0, "length": 100.0}
        for i, r in enumerate(returns)
    ]
    for e, value in zip(evals, f1 or []):  # drumming runs: validation onset F1 per evaluation
        e["f1"] = value
    x, y = [e["frames"] for e in evals], [e["return"] for e in evals]
    metrics = {
        "algo": "sac",
        "env": "pusher",
        "subreward": subreward,
        "seed": seed,
        "x_unit": "frames",
        "optimal_return": None,
        "budget": frames,
        "status": "completed",
        "frames": frames,
        "updates": frames - 1000,
        "episodes": frames // 100,
        "resumed_from": None,
        "elapsed_s": 12.5,
        "session_s": 12.5,
        "frames_per_s": 800.0,
        "updates_per_s": 720.0,
        "alpha": 0.2,
        "checkpoint": None,
        "evals": evals,
        "modes": {mode: {"auc": auc(x, y), "final_return": y[-1], "best_return": max(y)}},
    }
    (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    lines = ["mode,frame,return"] + [f"{mode},{int(e['frames'])},{float(e['return'])}" for e in evals]
    (run_dir / "curves.csv").write_text("\r\n".join(lines) + "\r\n")  # csv.writer's line ends
    cfg = {
        "runner": "neural",
        "seed": seed,
        "device": "cpu",
        "progress": False,
        "threads": 1,
        "resume": None,
        "algo": {
            "name": "sac",
            "alpha": 0.2,
            "learn_alpha": False,
            "gamma": 0.99,
            "frames": frames,
            "init_random_frames": 1000,
            "batch_size": 256,
            "eval_every": step,
            "eval_episodes": 5,
        },
        "env": {
            "name": "pusher",
            "kind": "gym",
            "id": "Pusher-v5",
            "time_limit": None,
            "terms": ["reward_near", "reward_dist", "reward_ctrl"],
            "subreward": subreward,
        },
        "shaping": {"modes": [mode], "subpolicies": subpolicies, "zero_reward": None, "where": "env", "n_samples": 16},
        "logger": {"backends": ["csv"], "flush_secs": 10},
    }
    (run_dir / ".hydra").mkdir()
    (run_dir / ".hydra" / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))


@pytest.fixture(scope="module")
def neural_multirun(tmp_path_factory) -> Path:
    """sweep/0..5 = seeds 0, 1, 2 x shaping none, value (one mode per folder) + two sub-policy runs in subs/."""
    root = tmp_path_factory.mktemp("neural")
    subs = [root / "subs" / "reach", root / "subs" / "push"]
    for i, sub in enumerate(subs):
        _write_neural_run(
            sub, seed=0, mode="none", returns=[-200, -150, -120, -110, -100 - i], frames=SUB_FRAMES, subreward=sub.name
        )
    job = 0
    for seed in range(3):
        for mode in ("none", "value"):
            _write_neural_run(
                root / "sweep" / str(job),
                seed=seed,
                mode=mode,
                returns=NEURAL_CURVES[seed, mode],
                subpolicies=[str(s) for s in subs],
            )
            job += 1
    return root


def _neural_group(root):
    groups = report.aggregate(report.collect_runs(root), root)
    return next(g for g in groups if g["env"] == "pusher" and not g["subreward"]), groups


def test_neural_runs_pair_by_seed_and_ratio_is_censored(neural_multirun):
    g, groups = _neural_group(neural_multirun)
    assert sorted(x["subreward"] or "" for x in groups) == ["", "push", "reach"]  # sub-policies stay apart
    assert g["optimal_return"] is None and not g["taxi"] and g["ratios"] == {}
    assert g["n_runs"] == 6 and g["n_seeds"] == 3 and [w["seed"] for w in g["rows"]] == [0, 1, 2]
    assert all(set(w["modes"]) == {"none", "value"} for w in g["rows"])
    assert not any("more than one run folder" in n or "config key" in n for n in g["notes"])
    assert "steps_to_99pct" not in g["stats"]["value"] and g["stats"]["value"]["n"] == 3
    tn = g["to_none_final"]
    assert tn["none"]["summary"]["values"] == [10_000, 6_000, 10_000] and "ratio" not in tn["none"]
    assert tn["value"]["summary"]["values"] == [4_000, 4_000, None]
    assert tn["value"]["summary"]["n_reached"] == 2 and tn["value"]["summary"]["mean_bound"]
    r = tn["value"]["ratio"]
    assert r["ratio"] == pytest.approx((4_000 + 4_000 + 10_000) / (10_000 + 6_000 + 10_000)) and r["ratio"] < 1
    assert r["kind"] == "lower" and r["censored_num"] == 1 and r["censored_den"] == 0
    assert r["per_seed"] == {"faster": 2, "slower": 1, "tie": 0, "unknown": 0}
    assert g["best_blend"] == "value" and g["best_by"] == "to_none_final"
    cost = g["subpolicy_cost"]
    assert cost["known"] and cost["total"] == 2 * SUB_FRAMES and len(cost["folders"]) == 2


def test_neural_report_layout(neural_multirun, tmp_path):
    import matplotlib.image as mpimg

    md = report.write_report(neural_multirun, tmp_path).read_text()
    assert md.startswith("# Blending report")
    sec = _group_section(md, "sac", "pusher")
    assert "optimal return: **unknown**" in sec and "skipped" in sec
    assert "99 % reached" not in sec and "| to 99 % |" not in sec and "### Ratio of steps-to-threshold" not in sec
    row = _row(sec, "value", "### Per-mode results")
    assert len(row) == 6 and row[1] == "3"
    row = _row(sec, "value", "### Frames to reach the unshaped run's final evaluation return")
    assert row[1] == "2/3" and row[2].startswith("≥") and row[4] == "4,000, 4,000, never (0, 1, 2)"
    assert row[5].startswith("≥0.692") and row[7] == "1 / 0 of 3" and row[8] == "2 / 1 / 0 / 0"
    assert _row(sec, "none", "### Frames to reach")[5] == "1 (reference)"
    assert "**100,000 frames** in all" in sec and "not counted" in sec
    assert "policy map" not in sec.lower() and not list(tmp_path.glob("policy_map_*"))
    assert "](curves_sac_pusher.png)" in sec and "no optimal line" in sec
    assert "## `sac` on `pusher` (sub-reward `reach`)" in md
    img = mpimg.imread(tmp_path / "curves_sac_pusher.png")
    assert img.ndim == 3 and img.shape[1] > 400


def test_neural_subpolicy_frames_unknown_when_unreachable(neural_multirun, tmp_path):
    root = tmp_path / "only_sweep"
    shutil.copytree(neural_multirun / "sweep", root / "sweep")
    for cfg in root.glob("sweep/*/.hydra/config.yaml"):  # point at folders that do not exist
        cfg.write_text(cfg.read_text().replace(str(neural_multirun / "subs"), str(tmp_path / "gone")))
    g, _ = _neural_group(root)
    assert not g["subpolicy_cost"]["known"] and g["subpolicy_cost"]["total"] is None
    md = report.write_report(root, tmp_path / "out").read_text()
    assert "sub-policies' own training frames: **unknown**" in md


def test_taxi_threshold_free_metric(written, multirun):
    from blend_rl.curves import steps_to

    md = written[0].read_text()
    assert md.startswith("# Taxi blending report")
    q = _group_section(md, "tabular_soft_q")
    head = "### Steps to reach the unshaped run's final evaluation return (paired per seed)"
    assert q.index("### Ratio of steps-to-threshold") < q.index(head) < q.index("### Figures")
    runs = [r for r in report.collect_runs(multirun) if r.algo == "tabular_soft_q"]
    g = next(x for x in report.aggregate(runs) if x["algo"] == "tabular_soft_q")
    for mode in ALL_MODES:
        want = [steps_to(*r.curves[mode], r.curves["none"][1][-1]) for r in runs]
        assert g["to_none_final"][mode]["summary"]["values"] == want
        assert _row(q, mode, head)[4].endswith("(0, 1, 2)")
    assert _row(q, "none", head)[5] == "1 (reference)"
    assert set(g["to_none_final"]) == set(ALL_MODES)


def test_drum_f1_levels_come_from_the_evaluations(tmp_path, capsys):
    # F1 per evaluation (at 2k, 4k, ..., 10k frames); the summary keys in metrics.json are absent on purpose:
    # any level the user asks for is read off the stored evaluations.
    f1 = {
        (0, "none"): [0.5, 0.6, 0.72, 0.85, 0.91],
        (0, "value"): [0.6, 0.75, 0.9, 0.92, 0.95],
        (1, "none"): [0.4, 0.5, 0.6, 0.65, 0.7],
        (1, "value"): [0.7, 0.8, 0.8, 0.85, 0.88],
    }
    for (seed, mode), values in f1.items():
        _write_neural_run(tmp_path / f"s{seed}" / mode, seed=seed, mode=mode, returns=[-9, -8, -7, -6, -5], f1=values)
    g = next(x for x in report.aggregate(report.collect_runs(tmp_path), tmp_path, f1_levels=(0.7, 0.9)))
    assert set(g["drum"]) == {"frames_to_f1_0.7", "frames_to_f1_0.9"}
    at7, at9 = g["drum"]["frames_to_f1_0.7"], g["drum"]["frames_to_f1_0.9"]
    assert at7["none"]["summary"]["values"] == [6_000, 10_000] and at7["value"]["summary"]["values"] == [4_000, 2_000]
    assert at7["value"]["ratio"]["ratio"] == pytest.approx(6_000 / 16_000)
    assert at9["none"]["summary"]["values"] == [10_000, None] and at9["value"]["summary"]["values"] == [6_000, None]
    assert at9["value"]["ratio"]["per_seed"]["unknown"] == 1  # neither reached 0.9 in seed 1
    # the best blending mode is judged by F1: the highest level a blending mode reached (0.9, seed 0 at 6 k)
    assert (g["best_blend"], g["best_by"]) == ("value", "frames_to_f1_0.9")
    curve = g["f1_curves"]["value"]
    assert list(curve["x"]) == [2_000, 4_000, 6_000, 8_000, 10_000] and curve["runs"].shape == (2, 5)
    assert curve["mean"] == pytest.approx([0.65, 0.775, 0.85, 0.885, 0.915])
    md = report.write_report(tmp_path, tmp_path / "out", f1_levels=(0.7,)).read_text()
    assert "| F1 0.7 | `value` | 2/2 |" in md and "| F1 0.9 |" not in md
    assert "best blending mode: `value`** (lowest mean frames to validation F1 0.7," in md
    assert "![validation F1](f1_sac_pusher.png)" in md
    assert (tmp_path / "out" / "f1_sac_pusher.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert report.main([str(tmp_path), "--out", str(tmp_path / "cli"), "--f1-levels", "0.8"]) == 0
    assert "| F1 0.8 | `none` | 1/2 |" in (tmp_path / "cli" / "report.md").read_text()
    with pytest.raises(SystemExit) as err:
        report.main([str(tmp_path), "--f1-levels", "90"])
    assert err.value.code == 2 and "an onset F1 level lies in (0, 1]" in capsys.readouterr().err


def test_drum_best_mode_by_final_f1_and_the_idle_return_note(tmp_path):
    # Learners from scratch: `none`'s return is highest at its first evaluation (an idle arm pays no effort cost),
    # so "frames to none's final return" is 2 k for every mode; the best mode must come from F1, and with no F1 level
    # reached by a blending mode, from the final F1.
    runs = {
        "none": ([-5, -9, -8, -7, -6], [0.0, 0.1, 0.1, 0.2, 0.2]),
        "value": ([-4, -9, -9, -9, -9], [0.0, 0.05, 0.1, 0.1, 0.1]),
        "value_corrected": ([-4, -9, -9, -9, -9], [0.0, 0.1, 0.1, 0.15, 0.15]),
    }
    for seed in (0, 1):
        for mode, (returns, f1) in runs.items():
            _write_neural_run(tmp_path / f"s{seed}" / mode, seed=seed, mode=mode, returns=returns, f1=f1)
    g = next(x for x in report.aggregate(report.collect_runs(tmp_path), tmp_path, f1_levels=(0.5,)))
    assert g["to_none_final"]["value"]["summary"]["values"] == [2_000, 2_000]  # what misled the old choice
    assert (g["best_blend"], g["best_by"]) == ("value_corrected", "final_f1")
    assert g["to_none_final"]["none"]["at_first_eval"] == 2
    md = report.write_report(tmp_path, tmp_path / "out", f1_levels=(0.5,)).read_text()
    assert "best blending mode: `value_corrected`** by mean final validation F1 (0.150; `none`: 0.200)" in md
    assert "Note: in 2 of 2 seeds `none`'s first evaluation already has a return at least its final one" in md


def test_report_package_modules_have_one_job_and_plots_alone_import_matplotlib():
    import ast

    package = REPO / "blend_rl" / "report"
    modules = sorted(package.glob("*.py"))
    assert {p.stem for p in modules} >= {"stats", "collect", "aggregate", "plots", "markdown", "compare", "__main__"}
    for path in modules:
        tree = ast.parse(path.read_text())
        assert ast.get_docstring(tree), f"{path.name}: no docstring saying its job"
        assert len(path.read_text().splitlines()) <= 600, f"{path.name}: over 600 lines"
        mpl = [
            n.lineno
            for n in ast.walk(tree)
            if isinstance(n, (ast.Import, ast.ImportFrom))
            and any((a.name if isinstance(n, ast.Import) else n.module or "").startswith("matplotlib") for a in n.names)
        ]
        assert not mpl or path.name == "plots.py", f"{path.name} imports matplotlib (lines {mpl}): only plots.py may"


def test_run_record_is_typed():
    import dataclasses

    assert dataclasses.is_dataclass(report.Run)
    assert {f.name for f in dataclasses.fields(report.Run)} >= {
        "run_dir",
        "algo",
        "env",
        "seed",
        "budget",
        "modes",
        "curves",
        "config",
    }


def test_gpi_critic_frames_are_reported_apart(neural_multirun, tmp_path):
    """gpi / gpi_init fit successor critics on task-env frames that the x axis of a learner does not hold."""
    root = tmp_path / "with_gpi"
    shutil.copytree(neural_multirun, root)
    subs = [str(root / "subs" / n) for n in ("reach", "push")]
    for cfg in root.glob("sweep/*/.hydra/config.yaml"):
        cfg.write_text(cfg.read_text().replace(str(neural_multirun), str(root)))
    for seed in range(3):
        for mode, key in (("gpi_init", "gpi_init"), ("gpi", "zero_shot")):
            run_dir = root / "sweep" / f"{mode}_{seed}"
            _write_neural_run(run_dir, seed=seed, mode=mode, returns=NEURAL_CURVES[seed, "value"], subpolicies=subs)
            m = json.loads((run_dir / "metrics.json").read_text())
            cost = {"frames": 1_500, "updates": 300}
            m[key] = {"gpi": cost, "subpolicies": subs} if key == "zero_shot" else cost
            (run_dir / "metrics.json").write_text(json.dumps(m))
    g, _ = _neural_group(root)
    assert g["gpi_critic_frames"] == {"gpi_init": [1_500], "gpi": [1_500]}
    md = _group_section(report.write_report(root, tmp_path / "out").read_text(), "sac", "pusher")
    assert "successor critics of GPI (`gpi_init` 1,500, `gpi` 1,500 task-env frames per run" in md
    g0, _ = _neural_group(neural_multirun)
    assert g0["gpi_critic_frames"] == {}
