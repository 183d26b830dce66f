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
from blend_rl.config import register_configs
from blend_rl.run import run

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ALL_MODES = ("none", "value", "value_corrected", "log_policy", "q_init", "q_sum", "gpi")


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
    table = section[section.index(table_start):]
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
    budget = [100] * 4
    r = report.paired_ratio([10, 20, 10, 20], [40, 60, 50, 50], budget, budget)
    assert r["kind"] == "exact" and r["ratio"] == pytest.approx(60 / 200)
    assert r["excludes_one"] and r["verdict"] == "faster" and r["per_seed"]["faster"] == 4
    r = report.paired_ratio([None, None, 90, None], [40, 60, 50, 50], budget, budget)
    assert r["kind"] == "lower" and r["verdict"] == "slower"  # censoring only makes the mode look faster
    r = report.paired_ratio([10, 20, 30, 40], [None, 60, None, 50], budget, budget)
    assert r["kind"] == "upper" and r["per_seed"] == {"faster": 4, "slower": 0, "tie": 0, "unknown": 0}
    r = report.paired_ratio([None] * 4, [None] * 4, budget, budget)
    assert r["kind"] == "unknown" and r["verdict"].startswith("no information")
    r = report.paired_ratio([10], [20], [100], [100])
    assert r["ratio"] == pytest.approx(0.5) and r["excludes_one"] is None and "no CI" in r["verdict"]


def test_map_walls_agree_with_the_exact_model():
    from blend_rl.envs.taxi import build_taxi_model, decode_state

    model = build_taxi_model(1.0)
    hits = (model.terms["wall"][:, :4, 0] != 0).numpy()
    from_model = {(*decode_state(s)[:2], a) for s, a in zip(*np.nonzero(hits))}
    assert report._map_walls() == from_model


# ---------------------------------------------------------------------------------------------------- real runs


def test_collect_and_aggregate_groups(multirun):
    runs = report.collect_runs(multirun)
    assert [(r["algo"], r["seed"]) for r in runs] == [("soft_vi", 0)] + [("tabular_soft_q", s) for s in range(3)]
    groups = report.aggregate(runs)
    assert [(g["algo"], g["env"], g["n_seeds"]) for g in groups] == [("soft_vi", "taxi", 1),
                                                                      ("tabular_soft_q", "taxi", 3)]
    q = groups[1]
    assert q["modes"] == list(ALL_MODES)
    assert set(q["ratios"]["steps_to_99pct"]) == set(ALL_MODES) - {"none"}
    assert q["best_blend"] in ("value", "value_corrected", "log_policy")
    assert q["curves"]["none"]["runs"].shape[0] == 3
    auc = [r["modes"]["none"]["auc"] for r in runs[1:]]
    assert q["stats"]["none"]["auc"]["mean"] == pytest.approx(np.mean(auc))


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
    for name in ("curves_tabular_soft_q_taxi.png", "policy_map_tabular_soft_q_taxi.png",
                 "curves_soft_vi_taxi.png", "policy_map_soft_vi_taxi.png"):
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
    runs = [r for r in report.collect_runs(multirun) if r["algo"] == "tabular_soft_q"]
    censored = [(m, k) for m in ALL_MODES for k in ("steps_to_99pct", "steps_to_95pct")
                if any(r["modes"][m][k] is None for r in runs)]
    assert censored, "5000 steps should leave some threshold unreached"
    for mode, key in censored:
        n_reached = sum(r["modes"][mode][key] is not None for r in runs)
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
    names = ["curves_tabular_soft_q_taxi.png", "policy_map_tabular_soft_q_taxi.png", "curves_soft_vi_taxi.png",
             "policy_map_soft_vi_taxi.png"]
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


def test_module_cli_exit_code(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "blend_rl.report", str(tmp_path)], capture_output=True, text=True,
                          cwd=REPO, timeout=120, check=False)
    assert proc.returncode == 2
    assert "no metrics.json found anywhere below" in proc.stderr


def test_passenger_equal_to_destination_is_an_input_error(multirun, tmp_path, capsys):
    assert report.main([str(multirun / "vi"), "--out", str(tmp_path), "--passenger", "B", "--destination", "B"]) == 2
    assert "pick a different destination" in capsys.readouterr().err


def test_metrics_contract_fields_survive(multirun):
    data = json.loads((multirun / "q" / "0" / "metrics.json").read_text())
    run_ = report.collect_runs(multirun / "q" / "0")[0]
    assert run_["budget"] == data["budget"] == 5000 and run_["x_unit"] == "steps"
    assert set(run_["curves"]) == set(data["modes"])
