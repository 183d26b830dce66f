"""blend_rl/DrumKit-v0: API checks, observation layout, reward terms, hit detection and rendering."""

import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch

import blend_rl.envs.drumkit as drumkit
from blend_rl.drum.skills import StrokeSkills, stroke_phase
from blend_rl.envs.drumkit.env import REWARD_TERMS, DrumKitConfig, DrumKitEnv
from blend_rl.envs.drumkit.hits import (
    Hit,
    HitDetector,
    read_hits_csv,
    speed_to_velocity,
    velocity_to_speed,
    write_hits_csv,
)
from blend_rl.envs.drumkit.wam import pad_geom_ids, strike_postures, tip_geom_id
from blend_rl.promp import ProMP

# Command-to-contact latency of a full-speed stroke from 12 cm above the snare with the default
# max_delta (measured: ~91 ms); the scripted strike starts this long before the onset.
STROKE_LEAD_S = 0.09


def _act_towards(env, goal):
    return np.clip((goal - env._target) / env.max_delta, -1.0, 1.0).astype(np.float32)


def _play(env, strokes, lift=True):
    """Hold the first stroke's 'above' posture, then for each (pad, down_at score time) drive the targets to
    the 'below' posture and lift back after the hit. Returns the per-step infos."""
    strokes = list(strokes)
    hi, _ = strike_postures(env.kit, strokes[0][0])
    goal, pending, infos = hi, list(strokes), []
    truncated = False
    while not truncated:
        if pending and env.score_time >= pending[0][1] - 1e-9:
            pad, _ = pending.pop(0)
            goal = strike_postures(env.kit, pad)[1]
        _, _, _, truncated, info = env.step(_act_towards(env, goal))
        infos.append(info)
        if info["hits"] and lift:
            goal = strike_postures(env.kit, info["hits"][0].pad)[0]
    return infos


def _skills(dof=7, with_velocities=False):
    g = np.random.default_rng(0)
    kit = DrumKitEnv(dof=dof).kit
    promps = {}
    for pad in kit.pad_names:
        hi, _ = strike_postures(kit, pad)
        lst = []
        for _ in range(2):
            w = np.repeat(hi[None, :, None], 6, 0).repeat(5, 2) + 0.05 * g.standard_normal((6, dof, 5))
            lst.append(ProMP.from_weights(torch.tensor(w.reshape(6, -1)), dof, 5, cov_reg=1e-3, sigma_y=1e-3))
        promps[pad] = lst
    return StrokeSkills(promps, with_velocities=with_velocities)


def _sum_terms(infos, key):
    return sum(i["reward_terms"][key] for i in infos)


def test_registered_and_gym_check_env():
    from gymnasium.utils.env_checker import check_env

    assert drumkit.ENV_ID in gym.registry
    env = gym.make(drumkit.ENV_ID, score=[[0.0, "snare", 100], [0.5, "tom", 80]])
    check_env(env.unwrapped)
    env.close()


def test_torchrl_check_env_specs():
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(drumkit.ENV_ID)
    check_env_specs(env)
    env.close()


def test_reward_terms_and_weighted_sum():
    weights = {"promp": 0.5, "vaj": 2.0, "hit": 3.0, "wrong": 4.0}
    env = DrumKitEnv(skills=_skills(), reward_weights=weights, score=[[0.3, "snare", 100], [0.8, "tom", 90]])
    env.reset(seed=1)
    infos = _play(env, [("snare", 0.3 - STROKE_LEAD_S), ("tom", 0.8 - STROKE_LEAD_S)])
    for info in infos:
        assert set(info["reward_terms"]) == set(REWARD_TERMS)
    env.reset(seed=1)
    rewards = []
    terms = []
    for _ in range(env.episode_steps):
        _, r, _, _, info = env.step(env.action_space.sample())
        rewards.append(r)
        terms.append(info["reward_terms"])
    for r, t in zip(rewards, terms, strict=True):
        assert r == pytest.approx(sum(weights[k] * t[k] for k in REWARD_TERMS), rel=1e-12, abs=1e-12)
    assert any(t["promp"] != 0.0 for t in terms) and all(t["vaj"] <= 0.0 for t in terms)


def test_observation_upcoming_notes_and_padding():
    score = [[0.0, "snare", 127], [0.3, "tom", 64], [2.5, "snare", 100]]
    env = DrumKitEnv(score=score, n_upcoming=4, horizon_s=2.0, init_noise=0.0, count_in_s=1.0)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    assert env.observation_space.contains(obs)
    lay = env.obs_layout
    np.testing.assert_allclose(obs[lay["qpos"]], env.data.qpos, atol=1e-6)
    np.testing.assert_allclose(obs[lay["target"]], env._target, atol=1e-6)
    np.testing.assert_allclose(obs[lay["tip_pos"]], env.data.site_xpos[env._tip_site], atol=1e-6)
    notes = obs[lay["notes"]].reshape(4, 4)  # (time until onset, snare, tom, velocity / 127)
    np.testing.assert_allclose(notes[0], [1.0, 1, 0, 1.0], atol=1e-6)
    np.testing.assert_allclose(notes[1], [1.3, 0, 1, 64 / 127], atol=1e-6)
    np.testing.assert_allclose(notes[2], [2.0, 1, 0, 100 / 127], atol=1e-6)  # 3.5 s away: clipped to horizon
    np.testing.assert_array_equal(notes[3], 0.0)  # past the score's end
    zero = np.zeros(env.dof, dtype=np.float32)
    for _ in range(105):  # 1.05 s: the first note (score time 0) has passed
        obs, *_ = env.step(zero)
    assert env.score_time == pytest.approx(0.05)
    notes = obs[lay["notes"]].reshape(4, 4)
    np.testing.assert_allclose(notes[0], [0.25, 0, 1, 64 / 127], atol=1e-5)
    np.testing.assert_allclose(notes[1], [2.0, 1, 0, 100 / 127], atol=1e-5)
    np.testing.assert_array_equal(notes[2:], 0.0)


def test_scripted_strike_gives_one_timed_hit_and_wrong_pad_is_penalised():
    onset = 0.5
    env = DrumKitEnv(score=[[onset, "snare", 100]], init_noise=0.0)
    env.reset(seed=0)
    infos = _play(env, [("snare", onset - STROKE_LEAD_S)])
    assert len(env.hits) == 1
    hit = env.hits[0]
    assert hit.pad == "snare" and abs(hit.time_s - onset) < 0.02 and 1 <= hit.velocity <= 127
    assert hit.speed > 0.3
    (hit_step,) = [i for i in infos if i["hits"]]
    assert hit_step["reward_terms"]["hit"] > np.exp(-1.0) and hit_step["events"]["credited"] == 1
    assert _sum_terms(infos, "wrong") == 0.0

    env.reset(seed=0)
    infos = _play(env, [("tom", onset - STROKE_LEAD_S)])
    assert [h.pad for h in env.hits] == ["tom"]
    (hit_step,) = [i for i in infos if i["hits"]]
    assert hit_step["reward_terms"]["wrong"] < 0.0 and hit_step["events"]["wrong_pad"] == 1
    assert hit_step["reward_terms"]["hit"] == 0.0
    assert _sum_terms(infos, "hit") == 0.0
    assert sum(i["events"]["missed"] for i in infos) == 1  # and the snare note was then missed
    assert _sum_terms(infos, "wrong") == pytest.approx(-2.0)

    env.reset(seed=0, options={"score": [[1.5, "snare", 100]]})  # a hit with no note nearby: extra
    infos = _play(env, [("snare", onset - STROKE_LEAD_S)])
    assert sum(i["events"]["extra"] for i in infos) == 1


def test_refractory_bounce_counts_once():
    # Drive the tip into the snare and hold it there: the springy head makes it bounce and re-touch.
    env = DrumKitEnv(score=[[0.5, "snare", 100]], init_noise=0.0)
    env.reset(seed=0)
    fine = HitDetector(pad_geom_ids(env.model), tip_geom_id(env.model), refractory_s=0.0015)
    hi, lo = strike_postures(env.kit, "snare")
    m, d = env.model, env.data
    d.ctrl[:] = hi
    for _ in range(400):
        mujoco.mj_step(m, d)
    d.ctrl[:] = lo
    default = env.detector
    default.reset()
    for _ in range(500):
        t = d.time
        mujoco.mj_step(m, d)
        default.step(d, t)
        fine.step(d, t)
    fine_times = [h.time_s for h in fine.hits]
    assert len(fine_times) >= 3, "expected the tip to bounce"
    gaps = np.diff(fine_times)
    assert (gaps < 0.030).any(), "expected a re-contact within 30 ms"
    # every default onset is a contact start, and no two default onsets are closer than 30 ms
    assert 1 <= len(default.hits) < len(fine.hits)
    assert all(h.pad == "snare" for h in default.hits)
    assert np.all(np.diff([h.time_s for h in default.hits]) >= 0.030 - 1e-9)
    assert default.hits[0].time_s == fine.hits[0].time_s


def test_missed_note_penalty():
    env = DrumKitEnv(score=[[0.2, "snare", 100], [0.6, "tom", 100]], hit_tolerance_s=0.1, miss_penalty=1.5)
    env.reset(seed=0)
    zero = np.zeros(env.dof, dtype=np.float32)
    missed_at = []
    total = 0.0
    truncated = False
    while not truncated:
        _, _, _, truncated, info = env.step(zero)
        total += info["reward_terms"]["wrong"]
        if info["events"]["missed"]:
            missed_at.append(info["score_time"])
    assert total == pytest.approx(-3.0)
    assert len(missed_at) == 2
    assert 0.3 < missed_at[0] <= 0.31 + 1e-9 and 0.7 < missed_at[1] <= 0.71 + 1e-9
    assert env.hits == [] and info["score_time"] == pytest.approx(0.6 + env.config.tail_s, abs=0.011)


def test_promp_term_matches_skills_and_is_constant_outside_windows():
    skills = _skills()
    env = DrumKitEnv(skills=skills, score=[[0.5, "snare", 100], [1.0, "tom", 100]], promp_outside=-3.0)
    env.reset(seed=0)
    zero = np.zeros(env.dof, dtype=np.float32)
    onsets = {"snare": [0.5], "tom": [1.0]}
    checked_in = checked_out = 0
    for _ in range(env.episode_steps):
        _, _, _, truncated, info = env.step(zero)
        now = info["score_time"]
        want = 0.0
        for pad in skills.pads:
            phase, active, _ = stroke_phase(now, onsets[pad], skills.pre_s, skills.post_s)
            if active:
                want += float(skills.log_density(pad, torch.tensor(env.data.qpos), torch.tensor(float(phase))))
            else:
                want += -3.0
        got = info["reward_terms"]["promp"]
        assert got == pytest.approx(want, rel=1e-4, abs=1e-6)
        checked_in += want != -6.0
        checked_out += want == -6.0
        if truncated:
            break
    assert checked_in > 50 and checked_out > 50
    # promp_floor clips each active pad's log-density from below
    floored = DrumKitEnv(skills=skills, score=[[0.0, "snare", 100]], promp_floor=1e6, count_in_s=0.2)
    floored.reset(seed=0)
    assert floored.step(zero)[4]["reward_terms"]["promp"] == pytest.approx(1e6)  # snare window; tom outside: 0
    assert DrumKitEnv().reset(seed=0) is not None  # skills=None -> promp term 0
    env0 = DrumKitEnv(score=[[0.0, "snare", 100]])
    env0.reset(seed=0)
    assert env0.step(zero)[4]["reward_terms"]["promp"] == 0.0


def test_determinism_with_seed():
    def run(seed):
        env = DrumKitEnv(config=DrumKitConfig(random_duration_s=2.0))
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        rewards = []
        for _ in range(60):
            obs, r, _, _, _ = env.step(env.action_space.sample())
            out.append(obs)
            rewards.append(r)
        return env.score, np.array(out), np.array(rewards)

    s1, o1, r1 = run(7)
    s2, o2, r2 = run(7)
    s3, o3, _ = run(8)
    assert s1 == s2 and np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert s1 != s3 or not np.array_equal(o1, o3)


def test_config_errors_and_dof4():
    with pytest.raises(TypeError, match="unexpected keyword argument 'bogus'"):
        DrumKitEnv(bogus=1)
    with pytest.raises(ValueError, match="control_hz"):
        DrumKitEnv(control_hz=300)
    with pytest.raises(ValueError, match="dof"):
        DrumKitEnv(dof=4, skills=_skills(dof=7))
    env = DrumKitEnv(dof=4, score=[[0.0, "tom", 90]])
    obs, _ = env.reset(seed=0)
    assert env.action_space.shape == (4,) and obs.shape == (3 * 4 + 6 + 4 * 4,)


def test_hits_csv_and_velocity_map(tmp_path):
    assert speed_to_velocity(0.0) == 1 and speed_to_velocity(0.3) == 1
    assert speed_to_velocity(3.0) == 127 and speed_to_velocity(10.0) == 127
    assert speed_to_velocity(velocity_to_speed(127)) == 127 and velocity_to_speed(127) == pytest.approx(3.0)
    vs = [speed_to_velocity(s) for s in np.linspace(0, 5, 200)]
    assert (np.diff(vs) >= 0).all()
    assert speed_to_velocity(velocity_to_speed(64)) == 64
    hits = [Hit(0.5, "snare", 100, 2.0), Hit(1.25, "tom", 3, 0.4)]
    path = tmp_path / "hits.csv"
    write_hits_csv(path, hits)
    assert path.read_text().splitlines()[0] == "time_s,pad,velocity"
    back = read_hits_csv(path)
    assert [(h.time_s, h.pad, h.velocity) for h in back] == [(0.5, "snare", 100), (1.25, "tom", 3)]


@pytest.mark.slow
def test_render_rgb_array_headless():
    code = textwrap.dedent(
        """
        import os
        os.environ["MUJOCO_GL"] = "egl"
        import numpy as np
        from blend_rl.envs.drumkit.env import DrumKitEnv
        env = DrumKitEnv(render_mode="rgb_array", render_width=160, render_height=120, score=[[0.0, "snare", 90]])
        env.reset(seed=0)
        img = env.render()
        assert isinstance(img, np.ndarray) and img.shape == (120, 160, 3) and img.dtype == np.uint8, img.shape
        assert img.std() > 0
        env.close()
        print("ok")
        """
    )
    env = {**os.environ, "MUJOCO_GL": "egl"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr[-2000:]
