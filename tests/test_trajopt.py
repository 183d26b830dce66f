"""Drum trajectory optimisation: the objective, kinematics, re-timing, files, and a short score end to end."""

from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import compose_config

from blend_rl.drum.config import TrajOptConfig, drumkit_options
from blend_rl.drum.trajopt import (
    DrumSetup,
    PlanProblem,
    TrajectoryError,
    TrajOptSettings,
    initial_plan,
    load_trajectory,
    optimise_score,
    retime_plan,
    save_trajectory,
    scale_strokes,
    tip_position_torch,
)
from blend_rl.envs.drumkit.kinematics import tip_position
from blend_rl.envs.drumkit.score import ScoreError

REPO = Path(__file__).resolve().parents[1]
SCORES = Path(__file__).resolve().parents[1] / "data" / "scores"
FAST = {"iterations": 150, "calibration_iterations": 30}


@pytest.fixture(scope="module")
def skills_path(tmp_path_factory):
    shipped = REPO / "data" / "drum" / "skills.pt"
    if shipped.is_file():
        return shipped
    from blend_rl.drum.fit_skills import fit_stroke_skills  # the shipped demonstrations, fitted here

    out = tmp_path_factory.mktemp("skills") / "skills.pt"
    fit_stroke_skills(REPO / "data" / "drum" / "demos.npz").save(out)
    return out


@pytest.fixture(scope="module")
def setup(skills_path):
    # The env of experiment=drum_trajopt (its rate bound env.max_delta=0.5: no planned target is clipped).
    s = DrumSetup(drumkit_options(compose_config(["experiment=drum_trajopt", f"env.skills={skills_path}"]).env))
    yield s
    s.close()


@pytest.fixture(scope="module")
def short_run(setup):
    torch.set_num_threads(1)
    score = setup.load_score([[0.0, "snare", 90], [0.6, "tom", 70], [1.2, "snare", 100]])
    settings = TrajOptSettings(**FAST)
    return settings, optimise_score(setup, score, settings)


def test_torch_tip_kinematics_match_numpy():
    q = np.random.default_rng(0).uniform(-1.5, 1.5, size=(6, 7))
    for dof in (7, 4):
        got = tip_position_torch(torch.as_tensor(q[:, :dof]), dof, 0.4).numpy()
        np.testing.assert_allclose(got, tip_position(q[:, :dof], dof, 0.4), atol=1e-12)


def test_settings_mirror_the_config_schema():
    from dataclasses import asdict

    assert asdict(TrajOptSettings()) == asdict(TrajOptConfig())
    with pytest.raises(ValueError, match="algo.windows must be one of"):
        TrajOptSettings(windows="both")
    with pytest.raises(ValueError, match="algo.torque_scale must be > 0"):
        TrajOptSettings(torque_scale=0.0)


def test_promp_term_is_eq_6_1(setup):
    """On well-separated notes the objective's ProMP term equals StrokeSkills.log_density summed over the windows."""
    score = setup.load_score([[0.0, "snare", 90], [0.8, "tom", 70]])
    problem = PlanProblem(setup, score, np.zeros(2), TrajOptSettings())
    x = initial_plan(problem, [1, 2]) + np.random.default_rng(1).normal(0.0, 0.01, (problem.n, setup.dof))
    with torch.no_grad():
        promp = float(problem.terms(torch.as_tensor(x))["promp"])
    skills = setup.skills
    expected = 0.0
    for pad in ("snare", "tom"):
        onsets = [n.time_s for n in score.notes if n.pad == pad]
        phase, active, _ = skills.phase(problem.times, onsets)
        expected += float(skills.log_density(pad, torch.as_tensor(x[active]), torch.as_tensor(phase[active])).sum())
    assert promp == pytest.approx(expected, rel=1e-9)


def test_retime_plan_plays_a_note_earlier(setup):
    score = setup.load_score([[0.0, "snare", 90]])
    n = setup.n_steps(score)
    t = np.arange(n + 1) * setup.dt
    plan = np.tile(setup.ready, (n + 1, 1))
    plan[:, 1] += 0.1 * np.exp(-(((t - 1.0) / 0.05) ** 2))  # a bump at the onset (count-in 1 s)
    moved = retime_plan(plan, setup, score, np.array([0.02]))
    assert np.argmax(moved[:, 1]) == np.argmax(plan[:, 1]) - 2  # 20 ms earlier = 2 control steps
    np.testing.assert_array_equal(moved[0], plan[0])
    np.testing.assert_array_equal(retime_plan(plan, setup, score, np.zeros(1)), plan)


def test_scale_strokes_scales_the_excursion_and_keeps_the_contact_posture(setup):
    score = setup.load_score([[0.0, "snare", 90], [1.0, "snare", 40]])
    n = setup.n_steps(score)
    t = np.arange(n + 1) * setup.dt - setup.count_in_s
    plan = np.tile(setup.ready, (n + 1, 1))
    lift = np.exp(-(((t + 0.1) / 0.04) ** 2)) + np.exp(-(((t - 0.9) / 0.04) ** 2))  # a lift before each onset
    plan[:, 1] += 0.1 * lift
    onsets = np.array([0.0, 1.0])
    louder = scale_strokes(plan, setup, onsets, [1.5, 0.5])
    k0, k1 = (int(round((o + setup.count_in_s) / setup.dt)) for o in onsets)
    np.testing.assert_allclose(louder[[k0, k1]], plan[[k0, k1]])  # the stick meets the pad where planned
    top0, top1 = k0 - int(round(0.1 / setup.dt)), k1 - int(round(0.1 / setup.dt))
    lift0, lift1 = (plan[top] - plan[k] for top, k in ((top0, k0), (top1, k1)))
    np.testing.assert_allclose(louder[top0] - louder[k0], 1.5 * lift0, atol=1e-5)  # held over the downstroke
    np.testing.assert_allclose(louder[top1] - louder[k1], 0.5 * lift1, atol=1e-5)
    np.testing.assert_array_equal(louder[0], plan[0])
    np.testing.assert_array_equal(scale_strokes(plan, setup, onsets, [1.0, 1.0]), plan)


@pytest.mark.slow
def test_follow_velocity_plays_soft_and_loud_notes(setup):
    torch.set_num_threads(1)
    # velocities between the stroke styles (calibrated at ~18 / 45 / 90): the nearest style alone is ~20 off
    score = setup.load_score([[0.0, "snare", 30], [0.8, "snare", 68], [1.6, "tom", 30], [2.4, "tom", 68]])
    errors = {}
    for follow in (False, True):
        result = optimise_score(setup, score, TrajOptSettings(**FAST, follow_velocity=follow))
        assert result.evaluation["f1"] == 1.0, result.evaluation["notes"]
        assert result.evaluation["timing_mean_abs_ms"] <= 3.0
        errors[follow] = result.evaluation["velocity_error"]
        assert (result.gains is not None) == follow
    assert errors[True] <= 10.0 and errors[True] < errors[False] - 5.0, errors


def test_bad_velocity_settings_are_refused():
    with pytest.raises(ValueError, match="velocity_gain_range"):
        TrajOptSettings(velocity_gain_range=[1.2, 2.0])
    with pytest.raises(ValueError, match="velocity_tol"):
        TrajOptSettings(velocity_tol=0)


@pytest.mark.slow
def test_short_inline_score_is_played_on_the_right_pads(short_run):
    settings, result = short_run
    ev = result.evaluation
    assert ev["f1"] == 1.0, ev["notes"]
    assert [h.pad for h in result.performance.hits] == ["snare", "tom", "snare"]
    assert ev["extra"] == ev["wrong_pad"] == ev["missed"] == 0
    assert ev["timing_mean_abs_ms"] <= 2.0
    assert result.performance.clipped_steps == 0
    assert result.targets.shape == (result.plan.shape[0] - 1, 7)
    assert {"loss", "promp", "vaj", "torque", "clearance", "strike"} <= set(result.history[-1])
    assert result.history[-1]["loss"] < result.history[0]["loss"]
    assert result.rounds and result.rounds[0]["round"] == 0
    assert set(result.calibration) == {"snare", "tom"} and len(result.calibration["snare"]) == 3


def test_trajectory_file_round_trip_and_corrupt_files(setup, short_run, tmp_path):
    settings, result = short_run
    path = tmp_path / "trajectory.npz"
    save_trajectory(path, setup, result, settings)
    stored = load_trajectory(path)
    np.testing.assert_array_equal(stored.targets, result.targets)
    assert stored.score.notes == result.score.notes
    assert stored.meta["settings"]["iterations"] == FAST["iterations"]
    with pytest.raises(TrajectoryError, match=r"does not exist.*python train.py experiment=drum_trajopt"):
        load_trajectory(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(TrajectoryError, match="cannot read trajectory file .*bad.npz"):
        load_trajectory(bad)
    other = tmp_path / "other.npz"
    np.savez(other, targets=np.zeros((3, 7)))
    with pytest.raises(TrajectoryError, match="other.npz: not a trajectory file \\(no 'format' array"):
        load_trajectory(other)


def test_bad_scores_are_refused_with_the_score_modules_errors(setup):
    with pytest.raises(ScoreError, match="closer than the playable minimum"):
        setup.load_score([[0.0, "snare", 90], [0.1, "tom", 90]])
    with pytest.raises(ScoreError, match="not on the kit"):
        setup.load_score([[0.0, "cowbell", 90]])
    with pytest.raises(ScoreError, match="not found|No such file|not a MIDI"):
        setup.load_score(str(SCORES / "no_such_score.mid"))
