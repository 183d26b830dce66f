"""The drum env as the learned policy sees it: the per-pad reward split, absolute actions, the neural (TorchRL)
drum env and its pad sub-rewards, and the fixed validation scores."""

import numpy as np
import pytest
import torch
from conftest import REPO, compose_config

from blend_rl.envs.drumkit.env import DrumKitEnv
from blend_rl.envs.drumkit.wam import strike_postures

SKILLS = str(REPO / "data" / "drum" / "skills.pt")


def _towards(env, goal):
    return np.clip((goal - env._target) / env.max_delta, -1.0, 1.0).astype(np.float32)


def test_pad_reward_terms_split_the_reward_by_pad():
    env = DrumKitEnv(
        score=[[0.5, "snare", 100], [1.2, "tom", 90]],
        skills=SKILLS,
        init_noise=0.0,
        reward_weights={"promp": 1e-3, "vaj": 2e-3, "hit": 10.0, "wrong": 5.0},
    )
    env.reset(seed=0)
    # Strike the tom while the snare note is open: a wrong-pad hit that lands on the tom (tom's error), and the
    # snare note is then missed (snare's error).
    hi, lo = strike_postures(env.kit, "tom")
    goal, sums, truncated, gap = hi, {}, False, 0.0
    while not truncated:
        if env.score_time >= 0.41:
            goal = lo
        _, reward, _, truncated, info = env.step(_towards(env, goal))
        pad_terms, terms = info["pad_reward_terms"], info["reward_terms"]
        gap = max(gap, abs(sum(pad_terms.values()) - reward))
        assert pad_terms["vaj"] == pytest.approx(2e-3 * terms["vaj"])
        assert pad_terms["promp_snare"] + pad_terms["promp_tom"] == pytest.approx(1e-3 * terms["promp"])
        for k, v in pad_terms.items():
            sums[k] = sums.get(k, 0.0) + v
        if info["hits"]:
            goal = hi
    assert gap < 1e-9
    assert sorted(sums) == ["hit_snare", "hit_tom", "promp_snare", "promp_tom", "vaj", "wrong_snare", "wrong_tom"]
    assert sums["hit_snare"] == sums["hit_tom"] == 0.0
    assert sums["wrong_tom"] <= -5.0  # the tom strike (wrong pad), plus the tom note it came too early for
    assert sums["wrong_snare"] == pytest.approx(-5.0)  # the missed snare note
    assert sums["promp_snare"] != 0.0 and sums["promp_tom"] != 0.0


def test_absolute_actions_pick_a_posture_reached_at_bounded_speed():
    env = DrumKitEnv(action_mode="absolute", action_range=0.5, max_delta=0.05, init_noise=0.0)
    env.reset(seed=0)
    ready = env._target.copy()
    env.step(np.ones(7, dtype=np.float32))
    np.testing.assert_allclose(env._target - ready, np.minimum(0.05, env._abs_center + env._abs_half - ready))
    for _ in range(30):
        env.step(np.ones(7, dtype=np.float32))
    np.testing.assert_allclose(env._target, np.minimum(ready + 0.5, env._q_hi))  # the box edge, within limits
    env.step(np.zeros(7, dtype=np.float32))  # back towards the ready posture, again by <= max_delta
    assert np.all(np.abs(env._target - np.minimum(ready + 0.5, env._q_hi)) <= 0.05 + 1e-12)
    with pytest.raises(ValueError, match="action_mode must be 'delta' or 'absolute'"):
        DrumKitEnv(action_mode="velocity")
    with pytest.raises(ValueError, match="action_range must be > 0"):
        DrumKitEnv(action_mode="absolute", action_range=0.0)


def test_neural_drum_env_reads_pad_terms_and_trains_on_one_pad():
    from torchrl.envs.utils import check_env_specs

    from blend_rl.neural.envs import env_terms, make_env

    cfg = compose_config(["experiment=drum_sac", "env.random_duration_s=2.0"])
    assert env_terms(cfg.env) == ("vaj", "promp_snare", "hit_snare", "wrong_snare", "promp_tom", "hit_tom", "wrong_tom")
    env = make_env(cfg.env, seed=0)
    check_env_specs(env)
    td = env.rollout(150)
    terms = td.get(("next", "reward_terms"))
    total = sum(terms.get(k) for k in terms.keys())
    torch.testing.assert_close(total, td.get(("next", "reward")), rtol=1e-4, atol=1e-3)

    snare = make_env(
        compose_config(["experiment=drum_sac", "env.random_duration_s=2.0", "env.subreward=snare"]).env, seed=0
    )
    td = snare.rollout(150)
    t = td.get(("next", "reward_terms"))
    expected = t.get("promp_snare") + t.get("hit_snare") + t.get("wrong_snare") + 0.5 * t.get("vaj")
    torch.testing.assert_close(td.get(("next", "reward")), expected)


def test_validation_scores_are_fixed_and_within_the_training_limits():
    from blend_rl.drum.policy import validation_scores

    env = DrumKitEnv(random_duration_s=8.0)
    a, b = validation_scores(env, 3), validation_scores(env, 3)
    assert [s.notes for s in a] == [s.notes for s in b] and len({s.notes for s in a}) == 3
    for s in a:
        times = [n.time_s for n in s.notes]
        assert len(times) > 3 and max(times) < 8.0 and min(np.diff(times)) >= 0.25 - 1e-9
        assert {n.pad for n in s.notes} <= {"snare", "tom"}
