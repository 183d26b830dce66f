"""The one sub-reward split check (blend_rl/envs/subrewards.py), shared by the tabular and the neural envs."""

import ast
from pathlib import Path

import pytest

from blend_rl.envs.subrewards import check_split

PACKAGE = Path(__file__).resolve().parents[1] / "blend_rl"


def test_a_partition_passes_and_comes_back_as_floats():
    split = {"a": {"x": 0.5}, "b": {"x": 0.5, "y": 1}}
    assert check_split(split, ["x", "y"]) == {"a": {"x": 0.5}, "b": {"x": 0.5, "y": 1.0}}
    assert check_split({}, ["x"]) == {}


def test_unknown_terms_and_weights_that_do_not_add_up_are_refused():
    with pytest.raises(ValueError, match=r"^env.subrewards.a uses unknown reward term\(s\) \['z'\]; the env's terms"):
        check_split({"a": {"z": 1.0}}, ["x"])
    with pytest.raises(ValueError, match=r"do not sum to the env reward.*\{'y': 0.0\}"):
        check_split({"a": {"x": 1.0}}, ["x", "y"])
    # a term that never rewards anything may be left out
    assert check_split({"a": {"x": 1.0}}, ["x", "y"], never_reward=["y"]) == {"a": {"x": 1.0}}


def test_both_env_layers_use_it():
    for rel in ("envs/taxi.py", "neural/envs.py"):
        tree = ast.parse((PACKAGE / rel).read_text())
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "check_split"]
        assert calls, f"{rel} no longer checks its split with blend_rl.envs.subrewards.check_split"
