"""bench/taxi_blending.py --out: run folders that `python -m blend_rl.report` reads into the bench's own figures.

One tiny bench (``--quick``, 2 seeds; exact and uniform-start sub-policies; the noisy env zero-shot only; the soft VI
tables with the non-terminal drop-off variant) writes its json and its run folders; the report of the folders must
have one group per (algo, env, sub-policy source) and in it one row per bench row (the variants ``+ec``, ``[0,1]``,
``~fade`` kept apart from their modes, not pooled as extra seeds), with the bench's steps to the threshold, final
returns and paired ratios to ``none``.
"""

from __future__ import annotations

import json
import math

import pytest
from conftest import cli

from blend_rl.report import aggregate, collect_runs, write_report

SEEDS = 2
SETTING = {"exact": "soft_vi", "uniform": "tabular_soft_q, uniform starts"}  # the report's sub-policy settings


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("taxi_bench")
    args = ["--quick", "--seeds", str(SEEDS), "--envs", "taxi,taxi_noisy", "--sources", "exact,uniform"]
    args += ["--zero-shot-only", "taxi_noisy", "--dropoff-nonterminal"]
    out = cli("bench/taxi_blending.py", *args, "--json", str(tmp / "bench.json"), "--out", str(tmp / "runs"))
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads((tmp / "bench.json").read_text())["results"], tmp / "runs", tmp


def _group_of(groups, key):
    """The report group holding the bench table ``key`` (``tabular_soft_q/<env>/<source>``, ``soft_vi/<env>[/...]``)."""
    parts = key.split("/")
    algo, env = parts[0], parts[1]
    setting = None
    if algo == "tabular_soft_q":
        setting = SETTING[parts[2]]
    elif parts[2:] == ["dropoff_nonterminal"]:
        env = "taxi_dropoff_nonterminal"
    found = [g for g in groups if (g["algo"], g["env"], g["subpolicy_setting"]) == (algo, env, setting)]
    assert len(found) == 1, (key, [(g["algo"], g["env"], g["subpolicy_setting"]) for g in groups])
    return found[0]


@pytest.mark.slow
def test_report_of_bench_out_has_every_row_with_the_bench_figures(bench):
    results, runs, _ = bench
    groups = aggregate(collect_runs(runs), runs)
    assert len(groups) == len(results) == 7  # 2 envs x 2 sources, soft VI on 2 envs and the drop-off variant
    for key, table in results.items():
        g = _group_of(groups, key)
        labels = [k for k in table if not k.startswith("_")]
        assert set(g["modes"]) == set(labels), key
        assert {"q_sum+ec"} <= set(labels) and (key.startswith("tabular_soft_q/taxi_noisy") or "value[0,1]" in labels)
        n = 1 if key.startswith("soft_vi") else SEEDS
        assert g["n_rows"] == g["n_seeds"] == n, key  # variants are rows of their own, not extra seeds
        assert not [note for note in g["notes"] if "config key" in note or "more than one run folder" in note], key
        assert math.isclose(g["optimal_return"], table["_optimal"], rel_tol=0, abs_tol=1e-9)
        which = "steps_to_95pct" if key.startswith("tabular_soft_q/taxi_noisy") else "steps_to_99pct"
        for label in labels:
            row = table[label]
            assert g["stats"][label][which]["values"] == row["steps"], (key, label)
            finals = g["stats"][label]["final_return"]["values"]
            assert finals == pytest.approx(row["final_return"], abs=1e-9), (key, label)
            if "ratio" in row:
                r, want = g["ratios"][which][label], row["ratio"]
                assert (r["kind"], r["verdict"]) == (want["kind"], want["verdict"]), (key, label)
                assert [r["ratio"], *r["ci"]] == pytest.approx([want["ratio"], *want["ci"]], nan_ok=True), (key, label)


@pytest.mark.slow
def test_report_markdown_has_a_table_row_per_variant(bench):
    results, runs, tmp = bench
    text = write_report(runs, tmp / "report").read_text()
    sections = text.split("\n## ")[1:]
    exact = next(s for s in sections if s.startswith("`tabular_soft_q` on `taxi`, sub-policies `soft_vi`"))
    table = exact.split("### Per-mode results")[1].split("\n\n")[1]
    rows = [line.split(" | ")[0].removeprefix("| ") for line in table.splitlines()[2:]]
    want = [k for k in results["tabular_soft_q/taxi/exact"] if not k.startswith("_")]
    assert sorted(r.split(" ")[0].strip("`") for r in rows) == sorted(want)
    for stem in ("tabular_soft_q_taxi_subs_soft_vi", "tabular_soft_q_taxi_subs_tabular_soft_q-uniform-starts"):
        assert (tmp / "report" / f"curves_{stem}.png").is_file()
        assert f"(curves_{stem}.png)" in text
