"""StrokeSkills (per-pad stroke ProMPs, Eq. 6.1 inner term) and the stroke-window phase rule."""

import math

import numpy as np
import pytest
import torch

from blend_rl.drum.skills import StrokeSkills, stroke_phase, stroke_phases_by_pad
from blend_rl.promp import ProMP


def _promp(dof=3, n_basis=5, shift=0.0, seed=0, duration=0.5):
    g = torch.Generator().manual_seed(seed)
    w = shift + 0.1 * torch.randn(6, dof * n_basis, generator=g, dtype=torch.float64)
    return ProMP.from_weights(w, dof, n_basis, cov_reg=1e-3, duration=duration, sigma_y=1e-4)


@pytest.fixture
def skills():
    return StrokeSkills({"snare": [_promp(seed=1), _promp(shift=0.5, seed=2)], "tom": [_promp(seed=3)]})


def test_properties(skills):
    assert skills.pads == ("snare", "tom")
    assert skills.dof == 3 and skills.state_dim == 3
    assert skills.window_s == pytest.approx(0.5) and skills.onset_phase == pytest.approx(0.7)


def test_log_density_is_logsumexp_of_promps(skills):
    y = torch.randn(4, 3, dtype=torch.float64)
    z = torch.tensor([0.0, 0.3, 0.7, 1.0], dtype=torch.float64)
    got = skills.log_density("snare", y, z)
    parts = torch.stack([p.log_prob(y, z) for p in skills.promps["snare"]])
    assert got.shape == (4,)
    torch.testing.assert_close(got, torch.logsumexp(parts, 0))
    # a single-ProMP pad is just that ProMP's density
    torch.testing.assert_close(skills.log_density("tom", y, z), skills.promps["tom"][0].log_prob(y, z))


def test_log_density_broadcasts_and_is_differentiable(skills):
    y = torch.randn(2, 5, 3, dtype=torch.float64, requires_grad=True)
    z = torch.linspace(0, 1, 5, dtype=torch.float64, requires_grad=True)
    out = skills.log_density("snare", y, z)
    assert out.shape == (2, 5)
    out.sum().backward()
    assert torch.isfinite(y.grad).all() and torch.isfinite(z.grad).all()
    # numpy inputs work too
    assert skills.log_density("tom", np.zeros(3), 0.5).shape == ()


def test_with_velocities():
    s = StrokeSkills({"snare": [_promp(), _promp(seed=4)]}, with_velocities=True)
    assert s.state_dim == 6
    y = torch.randn(3, 6, dtype=torch.float64)
    z = torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64)
    want = torch.logsumexp(torch.stack([p.log_prob(y, z, with_velocities=True) for p in s.promps["snare"]]), 0)
    torch.testing.assert_close(s.log_density("snare", y, z), want)
    with pytest.raises(ValueError, match="last dimension 6"):
        s.log_density("snare", torch.zeros(3), 0.5)


def test_validation_errors():
    with pytest.raises(ValueError, match="at least one pad"):
        StrokeSkills({})
    with pytest.raises(ValueError, match="empty ProMP list"):
        StrokeSkills({"snare": []})
    with pytest.raises(ValueError, match="n_dof"):
        StrokeSkills({"snare": [_promp(dof=3)], "tom": [_promp(dof=4)]})
    with pytest.raises(ValueError, match="expected a ProMP"):
        StrokeSkills({"snare": ["not a promp"]})
    s = StrokeSkills({"snare": _promp()})  # a bare ProMP is accepted as a one-element list
    with pytest.raises(KeyError, match="known pads: snare"):
        s.log_density("tom", torch.zeros(3), 0.5)
    with pytest.raises(ValueError, match="last dimension 3"):
        s.log_density("snare", torch.zeros(4), 0.5)


def test_save_load_roundtrip(tmp_path, skills):
    path = tmp_path / "skills.pt"
    skills.save(path)
    raw = torch.load(path, weights_only=True)  # plain tensors/values only
    assert raw["format"] == "blend_rl.drum.StrokeSkills"
    back = StrokeSkills.load(path)
    assert back.pads == skills.pads and back.pre_s == skills.pre_s and back.post_s == skills.post_s
    y = torch.randn(3, 3, dtype=torch.float64)
    z = torch.tensor([0.2, 0.5, 0.8], dtype=torch.float64)
    for pad in skills.pads:
        torch.testing.assert_close(back.log_density(pad, y, z), skills.log_density(pad, y, z))
    with pytest.raises(ValueError, match="not a stroke skills file"):
        StrokeSkills.from_state_dict({"format": "x"})


def test_stroke_phase_single_note():
    t = np.array([-0.40, -0.35, 0.0, 0.15, 0.16])
    phase, active, idx = stroke_phase(t, [0.0], 0.35, 0.15)
    np.testing.assert_array_equal(active, [False, True, True, True, False])
    np.testing.assert_allclose(phase, [0.0, 0.0, 0.7, 1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(idx, [-1, 0, 0, 0, -1])


def test_stroke_phase_overlap_rule_nearest_upcoming_or_current():
    # notes 250 ms apart: windows [-0.35, 0.15] and [-0.1, 0.4] overlap on [-0.1, 0.15]
    t = np.array([-0.05, 0.1, 0.15, 0.16, 0.3])
    phase, active, idx = stroke_phase(t, [0.0, 0.25])
    assert active.all()
    # the current note keeps the arm until its follow-through ends (t <= 0.15), then the next takes over
    np.testing.assert_array_equal(idx, [0, 0, 0, 1, 1])
    np.testing.assert_allclose(phase, [0.6, 0.9, 1.0, 0.52, 0.8], atol=1e-12)


def test_stroke_phase_torch_matches_numpy_and_unsorted_indices():
    onsets = [1.0, 0.0, 0.5]  # unsorted: indices refer to this order
    t = np.linspace(-0.6, 1.4, 41)
    p_np, a_np, i_np = stroke_phase(t, onsets)
    p_t, a_t, i_t = stroke_phase(torch.tensor(t), onsets)
    np.testing.assert_allclose(p_t.numpy(), p_np, atol=1e-12)
    np.testing.assert_array_equal(a_t.numpy(), a_np)
    np.testing.assert_array_equal(i_t.numpy(), i_np)
    assert i_np[np.searchsorted(t, 0.0 - 1e-9)] == 1  # t = 0 -> the note at 0.0, given second
    # phase is differentiable w.r.t. t
    tt = torch.tensor([0.0, 0.3], dtype=torch.float64, requires_grad=True)
    stroke_phase(tt, onsets)[0].sum().backward()
    torch.testing.assert_close(tt.grad, torch.full((2,), 2.0, dtype=torch.float64))


def test_stroke_phase_empty_and_bad_args():
    p, a, i = stroke_phase(np.array([0.0, 1.0]), [])
    assert not a.any() and (i == -1).all() and (p == 0).all()
    with pytest.raises(ValueError):
        stroke_phase(0.0, [0.0], pre_s=0.0, post_s=0.0)


def test_stroke_phases_by_pad_uses_global_indices():
    onsets = [0.0, 0.1, 0.5]
    pads = ["snare", "tom", "snare"]
    out = stroke_phases_by_pad(np.array([0.0, 0.3, 0.5]), onsets, pads, ["snare", "tom", "hihat"])
    np.testing.assert_array_equal(out["snare"][2], [0, 2, 2])  # 0.3: note 0's window ended at 0.15
    np.testing.assert_array_equal(out["tom"][2], [1, -1, -1])  # tom window ends at 0.25
    assert not out["hihat"][1].any()
    assert math.isclose(out["tom"][0][0], (0.0 - (0.1 - 0.35)) / 0.5)
