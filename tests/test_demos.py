"""Scripted drumming teacher (blend_rl.drum.teacher), its data (blend_rl.drum.stroke_demonstrations) and
stroke-ProMP fitting (blend_rl.drum.fit_skills)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from blend_rl.drum.fit_skills import fit_stroke_skills
from blend_rl.drum.fit_skills import main as fit_main
from blend_rl.drum.skills import StrokeSkills
from blend_rl.drum.stroke_demonstrations import (
    REGENERATE_HINT,
    DemoDataError,
    Demonstrations,
    load_demonstrations,
)
from blend_rl.drum.teacher import TeacherConfig, generate_demonstrations
from blend_rl.drum.teacher import main as demos_main
from blend_rl.envs.drumkit import wam
from blend_rl.envs.drumkit.kinematics import tip_position

REPO = Path(__file__).resolve().parents[1]
KIT = wam.KitSpec()
PADS = {p.name: p for p in KIT.pads}
STYLES = ("soft", "medium", "loud")


@pytest.fixture(scope="module")
def demos() -> Demonstrations:
    # 2 pads x 3 styles x 3 demos: well under a second of simulation.
    return generate_demonstrations(KIT, per_style=3, seed=0)


@pytest.fixture(scope="module")
def saved(demos, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("demos") / "demos.npz"
    demos.save(path)
    return path


# ---- the teacher -------------------------------------------------------------------------------------------


def test_shapes_and_window(demos):
    assert demos.pads == ("snare", "tom")
    assert demos.styles == STYLES
    assert demos.dof == 7 and demos.pre_s == 0.35 and demos.post_s == 0.15
    np.testing.assert_allclose(demos.times, np.arange(-35, 16) * 0.01, atol=1e-12)
    assert demos.times[35] == 0.0
    for pad in demos.pads:
        for style in STYLES:
            assert demos.positions[pad][style].shape == (3, 51, 7)
            assert demos.velocities[pad][style].shape == (3, 51, 7)
            for name in ("impact_speeds", "contact_errors", "timing_jitter"):
                assert getattr(demos, name)[pad][style].shape == (3,)
    np.testing.assert_allclose(demos.phases()[[0, 35, 50]], [0.0, 0.7, 1.0], atol=1e-12)


def test_each_stroke_hits_the_intended_pad_once_at_onset(demos):
    # Checked from the recorded joint positions alone, with the DH kinematics (independent of the teacher).
    at_onset = np.isclose(demos.times, 0.0)
    away = np.abs(demos.times) >= 0.03 - 1e-9
    for pad in demos.pads:
        spec = PADS[pad]
        (other,) = [p for p in PADS.values() if p.name != pad]
        for style in STYLES:
            tip = tip_position(demos.positions[pad][style], 7, KIT.stick_length)  # (N, T, 3)
            gap = tip[..., 2] - wam.TIP_RADIUS - spec.pos[2]  # tip bottom above the striking surface
            # At the onset the tip touches the surface (within the soft contact's penetration) ...
            assert np.all(np.abs(gap[:, at_onset]) < 2e-3), (pad, style, gap[:, at_onset])
            # ... inside the intended pad, far from the other one ...
            xy = tip[:, at_onset, :2][:, 0]
            assert np.all(np.linalg.norm(xy - np.array(spec.pos[:2]), axis=-1) < 0.3 * spec.radius)
            assert np.all(np.linalg.norm(xy - np.array(other.pos[:2]), axis=-1) > other.radius + 0.1)
            # ... and only once: clear of the pad away from the onset, lifted above it before the stroke.
            assert np.all(gap[:, away] > 2e-3), (pad, style, gap[:, away].min())
            assert np.all(gap.max(axis=1) > 0.04)
            # The simulated contact is within a few ms of the score onset; the calibration residual (error
            # minus the deliberate jitter) is far smaller.
            err = demos.contact_errors[pad][style]
            assert np.all(np.abs(err) < 5e-3), err
            assert np.all(np.abs(err - demos.timing_jitter[pad][style]) < 1e-3)


def test_loud_strokes_hit_harder_and_lift_higher(demos):
    for pad in demos.pads:
        speed = {s: demos.impact_speeds[pad][s].mean() for s in STYLES}
        assert speed["soft"] < speed["medium"] < speed["loud"], speed
        assert speed["loud"] > 2.5 * speed["soft"]
        lift = {
            s: (tip_position(demos.positions[pad][s], 7, KIT.stick_length)[..., 2].max(axis=1)).mean() for s in STYLES
        }
        assert lift["soft"] < lift["medium"] < lift["loud"]


def test_noise_makes_demos_differ(demos):
    q = demos.positions["snare"]["medium"]
    assert np.abs(q[0] - q[1]).max() > 1e-3
    # Posture noise reaches the joints the IK does not move (J3, J5, J7).
    assert np.ptp(q[:, 0, [2, 4, 6]], axis=0).min() > 1e-3


def test_deterministic_per_seed(demos):
    again = generate_demonstrations(KIT, per_style=3, seed=0, pads=["tom"])
    other = generate_demonstrations(KIT, per_style=3, seed=1, pads=["tom"])
    for style in STYLES:
        np.testing.assert_array_equal(again.positions["tom"][style], demos.positions["tom"][style])
        np.testing.assert_array_equal(again.impact_speeds["tom"][style], demos.impact_speeds["tom"][style])
        assert np.abs(other.positions["tom"][style] - demos.positions["tom"][style]).max() > 1e-3


def test_four_dof_arm():
    d = generate_demonstrations(wam.KitSpec(dof=4), per_style=2, seed=0, pads=["snare"])
    assert d.dof == 4 and d.positions["snare"]["loud"].shape == (2, 51, 4)
    tip = tip_position(d.positions["snare"]["loud"][:, 35], 4, KIT.stick_length)
    np.testing.assert_allclose(tip[:, 2] - wam.TIP_RADIUS, PADS["snare"].pos[2], atol=2e-3)


def test_config_validation():
    with pytest.raises(ValueError, match="multiple of control_dt"):
        TeacherConfig(pre_s=0.355)
    with pytest.raises(ValueError, match="per_style"):
        generate_demonstrations(KIT, per_style=1)
    with pytest.raises(ValueError, match="no pad 'kick'"):
        generate_demonstrations(KIT, per_style=2, pads=["kick"])


# ---- files -------------------------------------------------------------------------------------------------


def test_save_load_roundtrip(demos, saved):
    loaded = load_demonstrations(saved)
    assert loaded.pads == demos.pads and loaded.styles == demos.styles
    for pad in demos.pads:
        for style in STYLES:
            np.testing.assert_array_equal(loaded.positions[pad][style], demos.positions[pad][style])
            np.testing.assert_array_equal(loaded.contact_errors[pad][style], demos.contact_errors[pad][style])
    sidecar = json.loads(saved.with_suffix(".json").read_text())
    assert sidecar["settings"]["seed"] == 0 and sidecar["settings"]["per_style"] == 3
    assert sidecar["settings"]["kit"]["dof"] == 7
    assert set(sidecar["summary"]) == {"snare", "tom"}


def _rewrite(src: Path, dst: Path, edit) -> Path:
    with np.load(src) as f:
        arrays = {k: f[k] for k in f.files}
    edit(arrays)
    np.savez_compressed(dst, **arrays)
    return dst


def _check_message(exc: pytest.ExceptionInfo, path: Path, *parts: str) -> None:
    msg = str(exc.value)
    assert str(path) in msg, msg
    assert REGENERATE_HINT in msg, msg
    for part in parts:
        assert part in msg, msg


def test_load_missing_file(tmp_path):
    path = tmp_path / "nope.npz"
    with pytest.raises(FileNotFoundError) as exc:
        load_demonstrations(path)
    _check_message(exc, path)


def test_load_rejects_nan(saved, tmp_path):
    def edit(a):
        a["tom/loud/positions"] = a["tom/loud/positions"].copy()
        a["tom/loud/positions"][1, 7, 3] = np.nan

    path = _rewrite(saved, tmp_path / "nan.npz", edit)
    with pytest.raises(DemoDataError) as exc:
        load_demonstrations(path)
    _check_message(exc, path, "tom/loud/positions", "NaN", "demonstration 1")


def test_load_rejects_too_few_demos(saved, tmp_path):
    def edit(a):
        for name in ("positions", "velocities", "impact_speeds", "contact_errors", "timing_jitter"):
            a[f"snare/soft/{name}"] = a[f"snare/soft/{name}"][:1]

    path = _rewrite(saved, tmp_path / "few.npz", edit)
    with pytest.raises(DemoDataError) as exc:
        load_demonstrations(path)
    _check_message(exc, path, "snare/soft/positions", "at least 2")


def test_load_rejects_wrong_shapes(saved, tmp_path):
    def short(a):
        a["tom/soft/velocities"] = a["tom/soft/velocities"][:, :-1]

    path = _rewrite(saved, tmp_path / "short.npz", short)
    with pytest.raises(DemoDataError) as exc:
        load_demonstrations(path)
    _check_message(exc, path, "tom/soft/velocities", "(3, 50, 7)")

    def fewer_joints(a):
        a["tom/soft/positions"] = a["tom/soft/positions"][..., :4]

    path = _rewrite(saved, tmp_path / "dof.npz", fewer_joints)
    with pytest.raises(DemoDataError) as exc:
        load_demonstrations(path)
    _check_message(exc, path, "tom/soft/positions", "(N, 51, 7)")


def test_load_rejects_missing_pads_and_styles(saved, tmp_path):
    path = _rewrite(saved, tmp_path / "nostyle.npz", lambda a: a.pop("snare/medium/impact_speeds"))
    with pytest.raises(DemoDataError) as exc:
        load_demonstrations(path)
    _check_message(exc, path, "snare/medium/impact_speeds", "missing")

    with pytest.raises(DemoDataError) as exc:
        load_demonstrations(saved, pads=["snare", "hihat"])
    _check_message(exc, saved, "hihat")
    with pytest.raises(DemoDataError) as exc:
        load_demonstrations(saved, styles=["ghost"])
    _check_message(exc, saved, "ghost")


def test_load_rejects_foreign_npz(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(DemoDataError) as exc:
        load_demonstrations(path)
    _check_message(exc, path, "meta")


# ---- fitting -----------------------------------------------------------------------------------------------


def test_fit_reproduces_demo_mean(demos):
    skills = fit_stroke_skills(demos)
    assert isinstance(skills, StrokeSkills)
    assert skills.pads == ("snare", "tom") and skills.dof == 7
    assert (skills.pre_s, skills.post_s) == (demos.pre_s, demos.post_s)
    phase = torch.as_tensor(demos.phases())
    for pad in skills.pads:
        assert len(skills.promps[pad]) == 3
        for style, promp in zip(STYLES, skills.promps[pad], strict=True):
            assert promp.duration == pytest.approx(0.5)
            mean = promp.mean_trajectory(phase).numpy()
            err = np.abs(mean - demos.positions[pad][style].mean(0))
            # Tight everywhere except at the impact sample, where the rebound kinks the wrist trajectory.
            assert np.sqrt(np.mean(err**2)) < 6e-3, (pad, style)
            assert err.max() < 0.06, (pad, style)
            assert np.delete(err, 35, axis=0).max() < 0.03, (pad, style)
            # Well-conditioned marginals: positive definite with a floor set by cov_reg.
            eig = torch.linalg.eigvalsh(promp.cov_trajectory(phase))
            assert eig.min() > 1e-5


def test_fitted_promps_separate_the_pads(demos):
    # Fit on the first 2 demos per style, score the held-out 3rd against the other pad's demos.
    fit_part = demos.select()
    for name in ("positions", "velocities", "impact_speeds", "contact_errors", "timing_jitter"):
        field = getattr(fit_part, name)
        for pad in field:
            for style in field[pad]:
                field[pad][style] = field[pad][style][:2]
    skills = fit_stroke_skills(fit_part)
    phase = torch.as_tensor(demos.phases())
    for pad in skills.pads:
        other = "tom" if pad == "snare" else "snare"
        for style in STYLES:
            same = skills.log_density(pad, torch.as_tensor(demos.positions[pad][style][2]), phase)
            wrong = skills.log_density(pad, torch.as_tensor(demos.positions[other][style][2]), phase)
            assert torch.isfinite(same).all()
            assert (same > wrong).all(), (pad, style)
            assert (same - wrong).mean() > 100.0


def test_fit_with_velocities_and_from_path(saved):
    skills = fit_stroke_skills(saved, with_velocities=True, sigma_y=1e-2, pads=["tom"], styles=["loud"])
    assert skills.pads == ("tom",) and len(skills.promps["tom"]) == 1 and skills.state_dim == 14
    d = load_demonstrations(saved)
    state = np.concatenate([d.positions["tom"]["loud"][0], d.velocities["tom"]["loud"][0]], axis=-1)
    assert torch.isfinite(skills.log_density("tom", torch.as_tensor(state), torch.as_tensor(d.phases()))).all()


# ---- CLIs and shipped data ---------------------------------------------------------------------------------


def test_clis(tmp_path, capsys):
    demos_path, skills_path = tmp_path / "d.npz", tmp_path / "s.pt"
    assert demos_main(["--out", str(demos_path), "--per-style", "2", "--seed", "3"]) == 0
    assert fit_main(["--demos", str(demos_path), "--out", str(skills_path), "--n-basis", "10"]) == 0
    skills = StrokeSkills.load(skills_path)
    assert skills.pads == ("snare", "tom") and all(len(v) == 3 for v in skills.promps.values())
    assert json.loads(skills_path.with_suffix(".fit.json").read_text())["styles"] == list(STYLES)
    assert "wrote" in capsys.readouterr().out
    assert fit_main(["--demos", str(tmp_path / "missing.npz"), "--out", str(skills_path)]) == 2
    assert REGENERATE_HINT in capsys.readouterr().err


def test_shipped_data_loads():
    demos = load_demonstrations(REPO / "data" / "drum" / "demos.npz", pads=["snare", "tom"], styles=STYLES)
    assert demos.dof == 7 and all(demos.n_demos(p, s) == 10 for p in demos.pads for s in STYLES)
    skills = StrokeSkills.load(REPO / "data" / "drum" / "skills.pt")
    assert skills.pads == ("snare", "tom") and skills.dof == 7
    assert all(len(skills.promps[p]) == 3 for p in skills.pads)
    assert (skills.pre_s, skills.post_s) == (0.35, 0.15)
    q = torch.as_tensor(demos.positions["snare"]["loud"][0])
    phase = torch.as_tensor(demos.phases())
    assert (skills.log_density("snare", q, phase) > skills.log_density("tom", q, phase)).all()
