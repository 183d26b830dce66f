"""Config validation and bad input: every mistake fails early with a message that names the problem and the fix."""

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import compose_config
from hydra.errors import ConfigCompositionException
from omegaconf.errors import ValidationError

from blend_rl.run import BlendError, run
from blend_rl.schema import register_configs

REPO = Path(__file__).resolve().parents[1]
register_configs()
TINY = ["algo.steps=2000", "algo.subpolicy_steps=2000", "progress=false"]


def make_cfg(overrides):
    return compose_config(overrides)


def test_default_config_composes_with_types():
    cfg = make_cfg([])
    assert cfg.runner == "taxi_blend"
    assert cfg.algo.name == "tabular_soft_q" and isinstance(cfg.algo.alpha, float)
    assert list(cfg.shaping.modes) == [
        "none",
        "value",
        "value_corrected",
        "log_policy",
        "q_init",
        "gpi_init",
        "q_sum",
        "max_q",
        "gpi",
    ]
    assert cfg.env.subrewards.walls.wall == 1.0


def test_wrongly_typed_value_names_the_key():
    with pytest.raises((ValidationError, ConfigCompositionException), match="algo.alpha"):
        make_cfg(["algo.alpha=abc"])


def test_misspelt_key_is_rejected():
    with pytest.raises(ConfigCompositionException, match="alfa"):
        make_cfg(["algo.alfa=0.1"])


@pytest.mark.slow
def test_unknown_group_option_lists_valid_choices():
    out = subprocess.run([sys.executable, "train.py", "algo=foo"], cwd=REPO, capture_output=True, text=True)
    assert out.returncode != 0
    assert "Could not find 'algo/foo'" in out.stderr
    assert "soft_vi" in out.stderr and "tabular_soft_q" in out.stderr


def test_unknown_shaping_mode(tmp_path):
    cfg = make_cfg(TINY + ["shaping.modes=[none,valu]"])
    with pytest.raises(BlendError, match=r"unknown shaping mode\(s\) \['valu'\]; valid modes are"):
        run(cfg, run_dir=tmp_path)


def test_neural_only_mode_on_taxi_names_its_tabular_equal(tmp_path):
    with pytest.raises(BlendError, match=r"'advantage' is for neural .* use shaping=log_policy"):
        run(make_cfg(TINY + ["shaping=advantage"]), run_dir=tmp_path)


@pytest.mark.slow
def test_unknown_shaping_mode_on_the_command_line_exits_with_a_clean_message(tmp_path):
    out = subprocess.run(
        [sys.executable, "train.py", "shaping.modes=[bogus]", f"hydra.run.dir={tmp_path}"] + TINY,
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert "error: unknown shaping mode(s) ['bogus']" in out.stderr
    assert "Traceback" not in out.stderr


def test_missing_subpolicy_folder_names_path_and_command(tmp_path):
    missing = tmp_path / "no_such_run"
    cfg = make_cfg(TINY + [f"shaping.subpolicies_from={missing}"])
    with pytest.raises(BlendError) as err:
        run(cfg, run_dir=tmp_path / "run")
    assert str(missing) in str(err.value) and "python train.py experiment=taxi_blend" in str(err.value)


def test_folder_without_subpolicies_and_corrupt_file(tmp_path):
    cfg = make_cfg(TINY + [f"shaping.subpolicies_from={tmp_path}"])
    with pytest.raises(BlendError, match="holds no subpolicies.pt"):
        run(cfg, run_dir=tmp_path / "run")
    (tmp_path / "subpolicies.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(BlendError, match="cannot read .*subpolicies.pt"):
        run(cfg, run_dir=tmp_path / "run")


def test_subrewards_that_do_not_sum(tmp_path):
    cfg = make_cfg(TINY + ["env.subrewards.task.illegal=0.0"])
    with pytest.raises(BlendError, match="do not sum to the env reward.*illegal"):
        run(cfg, run_dir=tmp_path)


def test_incompatible_subpolicies_are_refused(tmp_path):
    first = tmp_path / "first"
    run(make_cfg(TINY + ["shaping=value"]), run_dir=first)
    cfg = make_cfg(TINY + ["shaping=value", f"shaping.subpolicies_from={first}", "algo.alpha=0.5"])
    with pytest.raises(BlendError, match="alpha=0.1.*alpha=0.5"):
        run(cfg, run_dir=tmp_path / "second")
    cfg = make_cfg(TINY + ["env=taxi_three_way", "shaping=value", f"shaping.subpolicies_from={first}"])
    with pytest.raises(BlendError, match=r"its sub-rewards are \['walls', 'task'\]"):
        run(cfg, run_dir=tmp_path / "third")


def test_a_split_can_be_redefined_on_the_command_line(tmp_path):
    cfg = make_cfg(
        TINY
        + [
            "~env.subrewards.task",
            "+env.subrewards.deliver={move: 1.0, dropoff: 1.0}",
            "+env.subrewards.legal={illegal: 1.0}",
            "shaping=value",
        ]
    )
    assert list(cfg.env.subrewards) == ["walls", "deliver", "legal"]
    metrics = run(cfg, run_dir=tmp_path)
    assert metrics["subpolicies"]["names"] == ["walls", "deliver", "legal"]
