"""Run folders saved before a key was renamed still resume and evaluate: ``experiment_name`` reads back as
``runner``, a run folder in ``shaping.subpolicies`` as ``shaping.subpolicies_from``
(blend_rl.config.upgrade_saved_config)."""

import json
import shutil
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from blend_rl.config import load_saved_config, upgrade_saved_config
from blend_rl.run import resume_config, run
from tests.conftest import TINY_SAC, compose_config

REPO = Path(__file__).resolve().parents[1]


def test_old_keys_map_to_todays():
    old = {"experiment_name": "taxi_blend", "seed": 3, "shaping": {"modes": ["value"], "subpolicies": "outputs/s0"}}
    assert upgrade_saved_config(old) == {
        "runner": "taxi_blend",
        "seed": 3,
        "shaping": {"modes": ["value"], "subpolicies": None, "subpolicies_from": "outputs/s0"},
    }
    new = {"runner": "neural", "shaping": {"subpolicies": ["a", "b"], "subpolicies_from": None}}
    assert upgrade_saved_config(new) == new  # today's config: unchanged, lists of sub-policy runs stay
    assert upgrade_saved_config(
        [
            "experiment=pusher_blend",
            "+experiment_name=neural",
            "shaping.subpolicies=outputs/s0",
            "shaping.subpolicies=[a]",
        ]
    ) == ["experiment=pusher_blend", "+runner=neural", "shaping.subpolicies_from=outputs/s0", "shaping.subpolicies=[a]"]


def test_the_shipped_policy_saved_with_experiment_name_reads_as_runner():
    saved = yaml.safe_load((REPO / "data" / "drum" / "policy" / ".hydra" / "config.yaml").read_text())
    assert "experiment_name" in saved and "runner" not in saved  # saved before the rename: the case under test
    cfg = load_saved_config(REPO / "data" / "drum" / "policy" / ".hydra" / "config.yaml")
    assert cfg.runner == saved["experiment_name"] == "neural" and "experiment_name" not in cfg


def _make_old(run_dir: Path) -> None:
    """Rewrite the run's saved config as an older blend_rl wrote it (experiment_name, no subpolicies_from)."""
    hydra = run_dir / ".hydra"
    cfg = yaml.safe_load((hydra / "config.yaml").read_text())
    cfg = {("experiment_name" if k == "runner" else k): v for k, v in cfg.items()}
    cfg["shaping"].pop("subpolicies_from")
    (hydra / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))


@pytest.fixture(scope="module")
def old_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("old") / "run"
    run(compose_config(TINY_SAC), run_dir=run_dir)
    _make_old(run_dir)
    assert "experiment_name" in (run_dir / ".hydra" / "config.yaml").read_text()
    return run_dir


@pytest.mark.slow
def test_an_old_run_resumes(old_run, tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(old_run, folder)
    given = ["experiment=sac_gym", "algo.frames=400", f"resume={folder}"]
    cfg = resume_config(compose_config(given), folder, given=given, choices={"experiment": "sac_gym"})
    assert cfg.runner == "neural" and cfg.algo.frames == 400
    metrics = run(compose_config([*TINY_SAC, "algo.frames=400", f"resume={folder}"]), run_dir=tmp_path / "unused")
    assert metrics["frames"] == 400 and metrics["status"] == "completed"


@pytest.mark.slow
def test_an_old_run_evaluates(old_run, tmp_path):
    from blend_rl.experiments.drum_trajopt import evaluate_run

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=[f"run={old_run}", "episodes=1", f"out={tmp_path / 'ev'}"])
    ev = evaluate_run(cfg)
    assert ev["episodes"] == 1 and json.loads((tmp_path / "ev" / "eval.json").read_text())["episodes"] == 1


def test_an_old_blend_run_that_reused_subpolicies_resumes_with_subpolicies_from(tmp_path):
    """resume=<old blend run> alone: its saved `shaping.subpolicies=<folder>` is today's `subpolicies_from`."""
    folder = tmp_path / "blend"
    (folder / ".hydra").mkdir(parents=True)
    cfg = OmegaConf.to_container(compose_config(["experiment=taxi_blend_neural"]), resolve=True)
    cfg["experiment_name"] = cfg.pop("runner")
    cfg["shaping"].pop("subpolicies_from")
    cfg["shaping"]["subpolicies"] = str(tmp_path / "s0")
    (folder / ".hydra" / "config.yaml").write_text(yaml.safe_dump(cfg))
    given = [f"resume={folder}"]
    resumed = resume_config(compose_config(given), folder, given=given, choices={"experiment": "taxi_blend"})
    assert resumed.runner == "neural_blend"
    assert resumed.shaping.subpolicies is None and resumed.shaping.subpolicies_from == str(tmp_path / "s0")
