"""Versioned files (:mod:`blend_rl.versioned`): every format round-trips through its own writer and reader, older
headers still read (the files under ``data/``), and a file of another version is refused in one line."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from blend_rl.versioned import HEADER_KEYS, FileFormat, FormatError, read_header

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data" / "drum"


def _formats() -> dict[str, tuple[FileFormat, str]]:
    """Every format the package writes: ``{label: (FileFormat, "torch" | "npz")}``."""
    from blend_rl.drum.planner_demonstrations import FORMAT as PLANNER
    from blend_rl.drum.stroke_demonstrations import FORMAT as STROKES
    from blend_rl.drum.trajopt.setup import FORMAT as TRAJECTORY
    from blend_rl.envs.drumkit.skills import FORMAT as SKILLS
    from blend_rl.neural.checkpoint import BUFFER_FORMAT, CHECKPOINT_FORMAT
    from blend_rl.neural.gpi import GPI_CRITICS_FORMAT
    from blend_rl.neural.saved_policy import POLICY_FORMAT
    from blend_rl.promp.model import FORMAT as PROMP
    from blend_rl.tabular.store import COMPOSITE_FORMAT, SUBPOLICY_FORMAT

    return {
        "policy": (POLICY_FORMAT, "torch"),
        "checkpoint": (CHECKPOINT_FORMAT, "torch"),
        "buffer": (BUFFER_FORMAT, "torch"),
        "subpolicies": (SUBPOLICY_FORMAT, "torch"),
        "composite": (COMPOSITE_FORMAT, "torch"),
        "promp": (PROMP, "torch"),
        "skills": (SKILLS, "torch"),
        "stroke_demos": (STROKES, "npz"),
        "planner_demos": (PLANNER, "npz"),
        "trajectory": (TRAJECTORY, "npz"),
        "gpi_critics": (GPI_CRITICS_FORMAT, "torch"),
    }


# ------------------------------------------------------------------------------------------------- the helper


def test_headers_old_and_new():
    assert read_header({"format": "blend_rl.neural_policy", "version": 3}) == ("blend_rl.neural_policy", 3)
    assert read_header({"format": "blend_rl.neural_policy.v1"}) == ("blend_rl.neural_policy", 1)  # before the helper
    assert read_header({"format": "blend_rl.promp.ProMP", "version": 1}) == ("blend_rl.promp.ProMP", 1)
    assert read_header({"x": 1}) == (None, None) and read_header([1]) == (None, None)


def test_formats_have_distinct_names_and_write_their_version():
    names = [f.name for f, _ in _formats().values()]
    assert len(set(names)) == len(names), names
    for fmt, _ in _formats().values():
        assert fmt.version in fmt.supported and fmt.header() == {"format": fmt.name, "version": fmt.version}


@pytest.mark.parametrize("label", sorted(_formats()))
def test_another_version_is_refused_in_one_line(label, tmp_path):
    fmt, kind = _formats()[label]
    path = tmp_path / f"x.{'pt' if kind == 'torch' else 'npz'}"
    if kind == "torch":
        torch.save({"format": fmt.name, "version": 99, "q": torch.zeros(2)}, path)
        load = fmt.load
    else:
        np.savez(path, format=np.array(fmt.name), version=np.array(99), meta=np.array("{}"))
        load = fmt.load_npz
    with pytest.raises(fmt.error) as info:
        load(path)
    msg = str(info.value)
    assert "\n" not in msg
    reads = ", ".join(str(v) for v in fmt.supported)
    assert msg == f"{path}: {fmt.what} of format version 99, this code reads version {reads} of {fmt.name}; {fmt.fix}"
    # another format entirely, and the pre-helper "<name>.v<N>" header of an unknown version
    if kind == "torch":
        torch.save({"format": "something.else", "version": 1}, path)
    else:
        np.savez(path, format=np.array("something.else"), version=np.array(1))
    with pytest.raises(fmt.error, match=rf"not a {re.escape(fmt.what)} file \(format 'something.else'"):
        load(path)
    if kind == "torch":
        unknown = max(fmt.supported) + 1
        torch.save({"format": f"{fmt.name}.v{unknown}"}, path)
        with pytest.raises(fmt.error, match=f"format version {unknown}, this code reads version {reads}"):
            load(path)


def test_reads_lists_the_versions_and_the_fix_can_be_the_callers(tmp_path):
    fmt = FileFormat("blend_rl.test", 3, what="test file", fix="make it again", reads=(2, 3))
    path = fmt.save({"a": torch.ones(1)}, tmp_path / "t.pt")
    assert fmt.load(path)["a"].item() == 1.0 and fmt.load(path)["version"] == 3
    torch.save({"format": "blend_rl.test", "version": 2}, path)
    assert fmt.load(path)["version"] == 2
    torch.save({"format": "blend_rl.test", "version": 1}, path)
    with pytest.raises(FormatError, match=r"reads version 2, 3 of blend_rl.test; run it with care$"):
        fmt.load(path, fix="run it with care")
    with pytest.raises(FormatError, match=r"t2.pt: no such file; make it again"):
        fmt.load(tmp_path / "t2.pt")
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(FormatError, match=r"^cannot read test file .*junk.pt \(.*\); make it again$"):
        fmt.load(tmp_path / "junk.pt")
    with pytest.raises(ValueError, match="contradicts"):
        fmt.save({"version": 1}, tmp_path / "t.pt")


def test_npz_round_trip_is_atomic_and_reads_the_older_meta_header(tmp_path):
    fmt = FileFormat("blend_rl.test_npz", 1, what="test archive", fix="make it again")
    path = fmt.save_npz({"x": np.arange(3), "meta": json.dumps({"k": 1})}, tmp_path / "a.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]  # no temporary left
    data = fmt.load_npz(path)
    np.testing.assert_array_equal(data["x"], np.arange(3))
    assert str(data["format"]) == "blend_rl.test_npz" and int(data["version"]) == 1
    old = tmp_path / "old.npz"  # the header inside the JSON meta (trajectories, stroke demonstrations before)
    np.savez(old, x=np.arange(2), meta=np.array(json.dumps({"format": "blend_rl.test_npz.v1"})))
    np.testing.assert_array_equal(fmt.load_npz(old)["x"], np.arange(2))
    np.savez(old, x=np.arange(2))
    with pytest.raises(FormatError, match="no 'format' array, nor a 'meta' array naming one"):
        fmt.load_npz(old)


# ---------------------------------------------------------------------------------------- each format's own I/O


def test_policy_the_shipped_one_loads_and_round_trips(tmp_path):
    from blend_rl.neural.saved_policy import POLICY_FILE, POLICY_FORMAT, load_policy

    shipped = DATA / "policy"
    assert read_header(torch.load(shipped / POLICY_FILE, weights_only=True))[0] == POLICY_FORMAT.name
    policy = load_policy(shipped)
    copy = tmp_path / "run"
    copy.mkdir()
    # written as the current version (a version-1 payload is a version-2 one without gpi_prior)
    POLICY_FORMAT.save({k: v for k, v in policy.source.items() if k not in HEADER_KEYS}, copy / POLICY_FILE)
    again = load_policy(copy)
    obs = torch.zeros(3, policy.signature["observation_dim"])
    action = torch.full((3, policy.signature["action_dim"]), 0.1)
    torch.testing.assert_close(again.q(obs, action), policy.q(obs, action), rtol=0, atol=0)
    torch.testing.assert_close(again.log_prob(obs, action), policy.log_prob(obs, action), rtol=0, atol=0)
    assert torch.load(copy / POLICY_FILE, weights_only=True)["version"] == POLICY_FORMAT.version == 2


def test_checkpoint_and_buffer_round_trip(tmp_path):
    from blend_rl.neural.checkpoint import (
        BUFFER_FORMAT,
        CHECKPOINT_FORMAT,
        CheckpointError,
        checkpoint_dir,
        load_latest_checkpoint,
    )

    folder = checkpoint_dir(tmp_path)
    folder.mkdir()
    BUFFER_FORMAT.save({"frames": 5, "data": {"x": torch.arange(4)}}, folder / "ckpt_000000000005.buffer.pt")
    sig = {"algo": "sac", "env": {"name": "Pendulum-v1"}}
    payload = {"frames": 5, "updates": 1, "signature": sig, "config": {}, "state": {}}
    CHECKPOINT_FORMAT.save({**payload, "buffer": "ckpt_000000000005.buffer.pt"}, folder / "ckpt_000000000005.pt")
    loaded, path = load_latest_checkpoint(tmp_path, sig)
    assert path.name == "ckpt_000000000005.pt" and loaded["frames"] == 5
    assert torch.equal(loaded["buffer_data"]["data"]["x"], torch.arange(4))
    torch.save({"format": "blend_rl.neural_checkpoint", "version": 7, **payload}, folder / "ckpt_000000000005.pt")
    with pytest.warns(UserWarning, match="training checkpoint of format version 7"), pytest.raises(CheckpointError):
        load_latest_checkpoint(tmp_path, sig)


def test_tabular_tables_round_trip(tmp_path):
    from blend_rl.tabular.store import (
        SUBPOLICY_FILE,
        SubPolicies,
        SubPolicyError,
        load_composite,
        load_subpolicies,
        save_composite,
    )

    sig = {"n_states": 3, "n_actions": 2, "terms": ["a"], "time_limit": 5, "transitions": "t", "term_values": {}}
    sub = SubPolicies(["a"], torch.rand(1, 3, 2, dtype=torch.float64), torch.zeros(3, 2, dtype=torch.float64), 0.1,
                      0.9, "soft_vi", 10, {"signature": sig, "config": None})  # fmt: skip
    sub.save(tmp_path)
    back = load_subpolicies(tmp_path, names=["a"], signature=sig, alpha=0.1, gamma=0.9)
    assert torch.equal(back.q, sub.q) and back.steps == 10
    save_composite(tmp_path, ["value"], torch.ones(1, 3, 2))
    assert torch.equal(load_composite(tmp_path)["value"], torch.ones(3, 2))
    torch.save({"format": "blend_rl.tabular_subpolicies", "version": 2}, tmp_path / SUBPOLICY_FILE)
    with pytest.raises(SubPolicyError, match=r"format version 2, this code reads version 1.*Produce one with"):
        load_subpolicies(tmp_path, names=["a"], signature=sig, alpha=0.1, gamma=0.9)


def test_promp_and_the_shipped_skills_round_trip(tmp_path):
    from blend_rl.envs.drumkit.skills import StrokeSkills
    from blend_rl.promp import ProMP

    skills = StrokeSkills.load(DATA / "skills.pt")  # written with {"format", "version"}: still read
    skills.save(tmp_path / "skills.pt")
    back = StrokeSkills.load(tmp_path / "skills.pt")
    assert back.pads == skills.pads
    promp = skills.promps[skills.pads[0]][0]
    promp.save(tmp_path / "p.pt")
    again = ProMP.load(tmp_path / "p.pt")
    torch.testing.assert_close(again.mu_w, promp.mu_w, rtol=0, atol=0)
    state = promp.state_dict()
    with pytest.raises(ValueError, match="ProMP.from_state_dict: saved ProMP of format version 2"):
        ProMP.from_state_dict({**state, "version": 2})


def test_stroke_demonstrations_the_shipped_ones_load_and_round_trip(tmp_path):
    from blend_rl.drum.stroke_demonstrations import FORMAT, load_demonstrations

    demos = load_demonstrations(DATA / "demos.npz")  # the header inside 'meta' (before the helper)
    path, sidecar = demos.save(tmp_path / "d.npz")
    back = load_demonstrations(path)
    assert back.pads == demos.pads and back.styles == demos.styles
    np.testing.assert_array_equal(back.times, demos.times)
    assert json.loads(sidecar.read_text())["format"] == FORMAT.name


def test_planner_demonstrations_the_shipped_ones_load_and_round_trip(tmp_path):
    from blend_rl.drum.planner_demonstrations import load_demos, save_demos

    demos = load_demos(DATA / "subskill_snare.npz")  # format "blend_rl.drum_planner_demos.v1" (before the helper)
    path = save_demos(tmp_path / "p.npz", demos)
    back = load_demos(path)
    assert "format" not in demos["meta"]  # the header is the file's, not the meta's (older files had both)
    assert back["meta"] == demos["meta"] and len(back["actions"]) == len(demos["actions"])
    np.testing.assert_array_equal(back["actions"][0], demos["actions"][0])
    assert int(np.load(path)["version"]) == 1


def test_a_trajectory_of_the_older_header_reads_and_another_version_does_not(tmp_path):
    from blend_rl.drum.trajopt.setup import FORMAT, TrajectoryError

    meta = {"format": "blend_rl.drum.trajectory.v1", "score": {}}
    old = tmp_path / "old.npz"
    np.savez(old, targets=np.zeros((2, 7)), plan=np.zeros((3, 7)), shifts=np.zeros(0), meta=np.array(json.dumps(meta)))
    assert FORMAT.load_npz(old)["targets"].shape == (2, 7)
    meta["format"] = "blend_rl.drum.trajectory.v3"
    np.savez(old, meta=np.array(json.dumps(meta)))
    with pytest.raises(TrajectoryError, match=r"old.npz: trajectory of format version 3.*experiment=drum_trajopt"):
        FORMAT.load_npz(old)
