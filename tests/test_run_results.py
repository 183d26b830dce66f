"""The run-folder results contract: ``curves.csv`` and ``metrics.json`` have one writer,
:func:`blend_rl.run_folder.write_results`, which every runner calls."""

from __future__ import annotations

import ast
import csv
import json
from pathlib import Path

import pytest

from blend_rl import run_folder
from blend_rl.run_folder import CURVES_FILE, METRICS_FILE, write_results
from tests.conftest import TINY_SAC, compose_config

PACKAGE = Path(__file__).resolve().parents[1] / "blend_rl"
RESULT_NAMES = {METRICS_FILE, CURVES_FILE, "METRICS_FILE", "CURVES_FILE"}
WRITERS = {"atomic_write", "atomic_write_json", "atomic_write_text", "open", "write_text", "write_bytes", "dump"}
#: The runners (the modules of blend_rl/experiments/) and the one writer's home.
RUNNERS = sorted(p for p in (PACKAGE / "experiments").glob("*.py") if p.name != "__init__.py")


def _names_a_result_file(node: ast.AST) -> bool:
    return any(
        (isinstance(n, ast.Constant) and n.value in RESULT_NAMES)
        or (isinstance(n, ast.Name) and n.id in RESULT_NAMES)
        or (isinstance(n, ast.Attribute) and n.attr in RESULT_NAMES)
        for n in ast.walk(node)
    )


def result_writes(source: str) -> list[int]:
    """Lines of ``source`` that write ``metrics.json`` / ``curves.csv`` themselves (a writing call naming one)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if name in WRITERS and any(_names_a_result_file(a) for a in [func, *node.args]):
                out.append(node.lineno)
    return out


def test_the_checker_sees_a_hand_written_result_file():
    src = """
atomic_write_json(run_dir / "metrics.json", m)
with atomic_write(run_dir / "curves.csv") as tmp: pass
(run_dir / METRICS_FILE).write_text("{}")
json.loads((run_dir / "metrics.json").read_text())  # reading is fine
"""
    assert sorted(result_writes(src)) == [2, 3, 4]


def test_only_run_folder_writes_the_result_files_and_every_runner_calls_it():
    home = PACKAGE / "run_folder.py"
    found = [
        f"{p.relative_to(PACKAGE.parent)}:{line}"
        for p in sorted(PACKAGE.rglob("*.py"))
        if p != home
        for line in result_writes(p.read_text())
    ]
    assert not found, f"write metrics.json / curves.csv through run_folder.write_results: {found}"
    assert {p.stem for p in RUNNERS} == {"drum_trajopt", "neural", "neural_blend", "taxi_blend"}
    for path in RUNNERS:
        calls = [
            n
            for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.Call) and getattr(n.func, "id", getattr(n.func, "attr", None)) == "write_results"
        ]
        assert calls, f"{path.name} writes no results through run_folder.write_results"


def check_contract(run_dir: Path, x_name: str) -> dict:
    """What every run folder's results look like; returns metrics."""
    metrics = json.loads((run_dir / METRICS_FILE).read_text())
    rows = list(csv.reader((run_dir / CURVES_FILE).read_text().splitlines()))
    assert rows[0] == ["mode", x_name, "return"]
    modes = {r[0] for r in rows[1:]}
    assert modes and modes <= set(metrics["modes"])
    for _, x, y in rows[1:]:
        int(x), float(y)
    assert (run_dir / METRICS_FILE).stat().st_mtime_ns >= (run_dir / CURVES_FILE).stat().st_mtime_ns
    return metrics


def test_write_results_writes_curves_then_metrics(tmp_path, monkeypatch):
    order = []
    real = run_folder.atomic_write_json

    def spy(path, obj):
        order.append((Path(path).name, (tmp_path / CURVES_FILE).is_file()))
        return real(path, obj)

    monkeypatch.setattr(run_folder, "atomic_write_json", spy)
    metrics = {"modes": {"none": {"auc": 1.0}, "value": {"auc": 2.0}}}
    assert write_results(tmp_path, metrics, {"none": [(0, 1), (10, 2.5)], "value": [(0.0, -1.0)]}) is metrics
    assert order == [(METRICS_FILE, True)]  # metrics.json last, once curves.csv is in place
    assert (tmp_path / CURVES_FILE).read_text() == "mode,frame,return\nnone,0,1.0\nnone,10,2.5\nvalue,0,-1.0\n"
    assert json.loads((tmp_path / METRICS_FILE).read_text()) == metrics
    assert sorted(p.name for p in tmp_path.iterdir()) == [CURVES_FILE, METRICS_FILE]  # no temporaries
    check_contract(tmp_path, "frame")


def test_write_results_refuses_a_curve_without_a_summary_before_writing(tmp_path):
    with pytest.raises(ValueError, match=r"curves of modes \['q_sum'\] have no entry in metrics\['modes'\]"):
        write_results(tmp_path, {"modes": {"none": {}}}, {"none": [], "q_sum": [(0, 1.0)]})
    assert list(tmp_path.iterdir()) == []
    write_results(tmp_path, {"eval": {"f1": 1.0}})  # no curves (trajectory optimisation): metrics.json alone
    assert [p.name for p in tmp_path.iterdir()] == [METRICS_FILE]


def test_a_taxi_run_keeps_the_contract(tmp_path):
    from blend_rl.run import run

    folder = tmp_path / "vi"
    run(compose_config(["algo=soft_vi", "algo.iterations=5", "progress=false"]), run_dir=folder)
    metrics = check_contract(folder, "iteration")
    assert metrics["x_unit"] == "iterations"


@pytest.mark.slow
def test_a_neural_run_keeps_the_contract(tmp_path):
    from blend_rl.run import run

    folder = tmp_path / "sac"
    run(compose_config(TINY_SAC), run_dir=folder)
    check_contract(folder, "frame")
