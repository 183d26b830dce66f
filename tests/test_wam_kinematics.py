"""Barrett WAM drum-kit model: MuJoCo kinematics vs. numpy DH, model contents, servo hold, pad strike, render."""

import os
import subprocess
import sys
import textwrap

import mujoco
import numpy as np
import pytest

from blend_rl.envs.drumkit import kinematics as K
from blend_rl.envs.drumkit import wam


@pytest.fixture(scope="module", params=[7, 4], ids=["7dof", "4dof"])
def dof(request):
    return request.param


@pytest.fixture(scope="module")
def kit(dof):
    return wam.KitSpec(dof=dof)


@pytest.fixture(scope="module")
def model(kit):
    return wam.build_model(kit)


# --- kinematics --------------------------------------------------------------------------------------


def test_dh_table_and_limits_are_the_published_ones():
    assert K.DH_ROWS == (
        (0.0, -np.pi / 2, 0.0),
        (0.0, np.pi / 2, 0.0),
        (0.045, -np.pi / 2, 0.55),
        (-0.045, np.pi / 2, 0.0),
        (0.0, -np.pi / 2, 0.3),
        (0.0, np.pi / 2, 0.0),
        (0.0, 0.0, 0.06),
    )
    np.testing.assert_array_equal(
        K.JOINT_LIMITS, [[-2.6, 2.6], [-2.0, 2.0], [-2.8, 2.8], [-0.9, 3.1], [-4.76, 1.24], [-1.6, 1.6], [-3.0, 3.0]]
    )


def test_dh_transform_matches_its_definition():
    theta, a, alpha, d = 0.3, 0.045, -0.7, 0.55
    c, s = np.cos(theta), np.sin(theta)
    rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    tz, tx = np.eye(4), np.eye(4)
    tz[2, 3], tx[0, 3] = d, a
    ca, sa = np.cos(alpha), np.sin(alpha)
    rx = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1.0]])
    np.testing.assert_allclose(K.dh_transform(theta, a, alpha, d), rz @ tz @ tx @ rx, atol=1e-15)


def test_zero_pose_points_straight_up():
    # Upper arm 0.55 + forearm 0.3 + palm 0.06 (7-DoF), or upper arm + 0.35 tool (4-DoF), along +z.
    np.testing.assert_allclose(K.forward_kinematics(np.zeros(7))[:3, 3], [0, 0, 0.91], atol=1e-12)
    np.testing.assert_allclose(K.forward_kinematics(np.zeros(4), dof=4)[:3, 3], [0, 0, 0.90], atol=1e-12)


def test_batched_fk_matches_single(dof):
    rng = np.random.default_rng(1)
    lim = K.joint_limits(dof)
    qs = rng.uniform(lim[:, 0], lim[:, 1], size=(5, 3, dof))
    batch = K.forward_kinematics_batch(qs, dof=dof)
    assert batch.shape == (5, 3, 4, 4)
    for idx in np.ndindex(5, 3):
        np.testing.assert_allclose(batch[idx], K.forward_kinematics(qs[idx], dof=dof), atol=1e-12)


def test_mujoco_stick_mount_matches_dh_fk(dof, kit, model):
    data = mujoco.MjData(model)
    mount, tip = wam.mount_site_id(model), wam.tip_site_id(model)
    lim = K.joint_limits(dof)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        T = K.forward_kinematics(q, dof=dof)
        assert np.abs(data.site_xpos[mount] - T[:3, 3]).max() <= 1e-6
        assert np.abs(data.site_xmat[mount].reshape(3, 3) - T[:3, :3]).max() <= 1e-9
        assert np.abs(data.site_xpos[tip] - K.tip_position(q, dof, kit.stick_length)).max() <= 1e-6


def test_tip_ik_reaches_target():
    target = np.array([0.55, 0.1, -0.3])
    q = K.tip_ik(target, wam.ready_posture(7), 7, active=(0, 1, 3, 5))
    assert np.linalg.norm(K.tip_position(q) - target) < 1e-6
    assert np.all(q >= K.JOINT_LIMITS[:, 0]) and np.all(q <= K.JOINT_LIMITS[:, 1])


# --- model contents ------------------------------------------------------------------------------------


@pytest.mark.parametrize("n_pads", [1, 2, 3, 4])
def test_model_compiles_for_one_to_four_pads(n_pads):
    pads = wam.FOUR_PAD_KIT[:n_pads]
    model = wam.build_model(wam.KitSpec(pads=pads))
    ids = wam.pad_geom_ids(model)
    assert list(ids) == [p.name for p in pads]
    for p in pads:
        g = ids[p.name]
        assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) == f"pad_{p.name}"
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
        np.testing.assert_allclose(model.geom_size[g][:2], [p.radius, p.thickness / 2])
        # Striking surface (top of the cylinder) is at the configured position.
        np.testing.assert_allclose(model.geom_pos[g] + [0, 0, p.thickness / 2], p.pos, atol=1e-12)
    assert list(wam.pad_site_ids(model)) == [p.name for p in pads]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"pads": ()}, "1 to 4 pads, got 0"),
        ({"pads": wam.FOUR_PAD_KIT + (wam.PadSpec("crash", (0.3, 0.6, 0.0)),)}, "1 to 4 pads, got 5"),
        ({"dof": 5}, "dof must be 4 or 7"),
        ({"pads": (wam.PadSpec("snare", (0.6, 0.3, -0.3)), wam.PadSpec("snare", (0.6, -0.3, -0.3)))}, "unique"),
        ({"pads": (wam.PadSpec("a", (0.6, 0.0, -0.3)), wam.PadSpec("b", (0.65, 0.0, -0.3)))}, "intersect"),
        ({"pads": (wam.PadSpec("low", (0.6, 0.0, -1.1)),)}, "below the floor"),
        ({"stick_length": -0.1}, "stick_length must be > 0"),
    ],
)
def test_kitspec_rejects_bad_configs(kwargs, message):
    with pytest.raises(ValueError, match=message):
        wam.KitSpec(**kwargs)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"name": "my snare", "pos": (0.5, 0.0, -0.3)}, "letters, digits or underscores"),
        ({"name": "snare", "pos": (0.5, 0.0)}, "three finite numbers"),
        ({"name": "snare", "pos": (0.5, 0.0, -0.3), "radius": 0.0}, "radius must be > 0"),
    ],
)
def test_padspec_rejects_bad_pads(kwargs, message):
    with pytest.raises(ValueError, match=message):
        wam.PadSpec(**kwargs)


def test_kitspec_accepts_plain_config_mappings():
    kit = wam.KitSpec(pads=[{"name": "snare", "pos": [0.6, 0.0, -0.35], "radius": 0.12}], dof=4)
    assert kit.pads == (wam.PadSpec("snare", (0.6, 0.0, -0.35), radius=0.12),)
    assert kit.pad_names == ("snare",)


def test_arm_mass_and_joint_ranges(dof, model):
    ids = wam.link_body_ids(model)
    np.testing.assert_allclose(model.body_mass[ids], wam.link_masses(dof), rtol=1e-12)
    assert model.body_mass[ids].sum() == pytest.approx(sum(wam.link_masses(dof)), rel=1e-12)
    assert model.njnt == dof and model.nu == dof
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    assert names == list(wam.joint_names(dof))
    assert np.all(model.jnt_limited)
    np.testing.assert_array_equal(model.jnt_range, K.JOINT_LIMITS[:dof])


def test_actuators_are_position_servos_over_the_joint_range(dof, model):
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(model.nu)]
    assert names == list(wam.actuator_names(dof))
    for a in range(model.nu):
        j = model.actuator_trnid[a, 0]
        assert model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and j == a
        # A position actuator is gain kp on ctrl plus affine bias -kp*q - kv*qdot.
        assert model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        assert model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
        kp = model.actuator_gainprm[a, 0]
        assert kp == wam.KP[a] and model.actuator_biasprm[a, 1] == -kp
        assert model.actuator_biasprm[a, 2] == -wam.KV[a]
        assert model.actuator_ctrllimited[a] and model.actuator_forcelimited[a]
        np.testing.assert_array_equal(model.actuator_ctrlrange[a], model.jnt_range[j])
        np.testing.assert_array_equal(model.actuator_forcerange[a], [-wam.FORCE_LIMITS[a], wam.FORCE_LIMITS[a]])


def test_scene_settings(model):
    assert model.opt.timestep == 0.001
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -9.81])
    assert model.vis.quality.shadowsize == 1024
    assert (model.vis.global_.offwidth, model.vis.global_.offheight) == (640, 480)
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "side") >= 0
    assert model.nlight >= 1


def test_only_the_tip_starts_contacts(model):
    tip = wam.tip_geom_id(model)
    assert model.geom_type[tip] == mujoco.mjtGeom.mjGEOM_SPHERE
    for g in range(model.ngeom):
        if g != tip:
            assert model.geom_contype[g] == 0, mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
    pads = set(wam.pad_geom_ids(model).values())
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    touchable = {g for g in range(model.ngeom) if model.geom_contype[tip] & model.geom_conaffinity[g]}
    assert touchable == pads | {floor}


def test_default_pads_reachable_from_comfortable_postures(kit):
    lim = K.joint_limits(kit.dof)
    for pad in kit.pads:
        for q, dz in zip(wam.strike_postures(kit, pad.name, above=0.12, below=0.0), (0.12, 0.0), strict=True):
            target = np.array(pad.pos) + [0, 0, dz]
            assert np.linalg.norm(K.tip_position(q, kit.dof, kit.stick_length) - target) < 1e-5
            # "Comfortable": every joint at least 0.2 rad inside its range.
            assert np.all(q > lim[:, 0] + 0.2) and np.all(q < lim[:, 1] - 0.2)


# --- dynamics ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("pose", ["ready", "outstretched"])
def test_servos_hold_posture_under_gravity(dof, model, pose):
    # Outstretched: upper arm pitched 1.2 rad forward, elbow nearly straight: near-worst gravity load on J2.
    target = wam.ready_posture(dof) if pose == "ready" else np.array([0.3, 1.2, 0.2, 0.3, 0.0, 0.4, 0.0])[:dof]
    data = mujoco.MjData(model)
    data.qpos[:] = target
    data.ctrl[:] = target
    mujoco.mj_step(model, data, nstep=1000)
    assert np.abs(data.qpos - target).max() < 0.02
    assert np.abs(data.qvel).max() < 0.05  # settled, not ringing


def test_strike_contacts_pad_and_does_not_pass_through(kit, model):
    pad = kit.pads[0]
    above, below = wam.strike_postures(kit, pad.name, above=0.12, below=0.03)
    data = mujoco.MjData(model)
    data.qpos[:] = above
    data.ctrl[:] = above
    mujoco.mj_step(model, data, nstep=200)
    tip_g, pad_g, tip_s = wam.tip_geom_id(model), wam.pad_geom_ids(model)[pad.name], wam.tip_site_id(model)
    data.ctrl[:] = below  # FK puts the tip 3 cm under the pad surface: the servos drive it into the pad
    touched, min_z = False, np.inf
    for _ in range(400):
        mujoco.mj_step(model, data)
        min_z = min(min_z, data.site_xpos[tip_s][2])
        for c in data.contact[: data.ncon]:
            assert tip_g in (c.geom1, c.geom2)  # nothing but the tip ever collides
            touched |= {c.geom1, c.geom2} == {tip_g, pad_g}
    assert touched
    assert min_z > pad.pos[2] - pad.thickness  # tip centre never below the pad bottom
    assert min_z > pad.pos[2]  # in fact it rests on the surface, penetrating less than its radius


# --- rendering ------------------------------------------------------------------------------------------------

_RENDER_SCRIPT = textwrap.dedent(
    """
    import sys

    try:  # importing mujoco already loads the GL backend named by MUJOCO_GL, so it goes inside the try
        import mujoco
        from blend_rl.envs.drumkit.wam import build_model

        model = build_model()
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, 0)
        mujoco.mj_forward(model, data)
        with mujoco.Renderer(model, height=48, width=64) as renderer:
            renderer.update_scene(data, camera="side")
            frame = renderer.render()
    except Exception as exc:  # report *why* on one line; a crash (signal) would fail the test instead
        print("RENDER_FAILED", type(exc).__name__, exc)
        sys.exit(3)
    print("FRAME", frame.shape, float(frame.mean()))
    """
)


def _render_headless(backend: str) -> subprocess.CompletedProcess:
    """Render one 64x48 frame in a fresh process: the GL backend is fixed at mujoco import time."""
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    return subprocess.run([sys.executable, "-c", _RENDER_SCRIPT], env=env, capture_output=True, text=True, timeout=120)


def test_renders_headless_with_egl_or_fails_clearly():
    proc = _render_headless("egl")
    if proc.returncode == 0:
        line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("FRAME"))
        assert "(48, 64, 3)" in line
        assert float(line.split()[-1]) > 5.0  # not a black frame
    else:
        # No usable EGL here: creating the context must raise a Python exception (reported by the script),
        # not crash the interpreter or hang.
        assert proc.returncode == 3 and "RENDER_FAILED" in proc.stdout, (proc.returncode, proc.stdout, proc.stderr)
