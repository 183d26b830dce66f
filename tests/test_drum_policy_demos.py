"""Planner demonstrations for the drum policy: the shipped file replays to the planner's performance, round
trip, merge and refusals, per-pad (sub-skill) demonstrations, and how the demonstration replay feeds training
(batch share, demo_limit, shaping applied to the demonstrations)."""

import numpy as np
import pytest
import torch
from conftest import DRUM_DEMOS as DEMOS
from conftest import compose_config


def test_shipped_planner_demos_replay_to_the_planners_performance():
    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.metrics import evaluate_performance
    from blend_rl.drum.planner_demonstrations import load_demos
    from blend_rl.drum.policy import make_drum_env
    from blend_rl.envs.drumkit.score import Note, Score

    options = drumkit_options(compose_config(["experiment=drum_sac"]).env)
    demos = load_demos(DEMOS, options)
    f1 = demos["meta"]["planner"]["f1"]
    assert len(demos["scores"]) >= 16 and np.mean(f1) >= 0.97 and min(f1) >= 0.85
    env = make_drum_env(options)
    pads = env.pad_names
    for notes, actions in list(zip(demos["scores"], demos["actions"], strict=True))[:2]:
        score = Score(tuple(Note(t, pads[int(p)], int(v)) for t, p, v in notes))
        env.reset(options={"score": score})
        assert env.episode_steps == len(actions) and np.abs(actions).max() <= 1.0
        for a in actions:
            env.step(a)
        assert evaluate_performance(score, env.hits, pads=pads)["f1"] >= 0.9


@pytest.mark.slow
def test_planner_demos_round_trip_and_refuse_other_settings(tmp_path):
    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.planner_demonstrations import DemoError, load_demos, make_planner_demos, save_demos

    cfg = compose_config(["experiment=drum_sac", "env.random_duration_s=1.5"])
    tcfg = compose_config(["experiment=drum_trajopt", "algo.iterations=100", "algo.calibration_iterations=30"])
    from omegaconf import OmegaConf

    options = drumkit_options(cfg.env)
    demos = make_planner_demos(options, OmegaConf.to_container(tcfg.algo), n_scores=1)
    path = save_demos(tmp_path / "d.npz", demos)
    back = load_demos(path, options)
    np.testing.assert_array_equal(back["actions"][0], demos["actions"][0])
    assert back["meta"]["env"]["control_hz"] == 50.0
    with pytest.raises(DemoError, match=r"other env settings \(control_hz: file 50.0, run 100.0\).*planner_demos"):
        load_demos(path, {**options, "control_hz": 100.0})
    with pytest.raises(DemoError, match="does not exist.*python -m blend_rl.drum.planner_demonstrations"):
        load_demos(tmp_path / "missing.npz")
    (tmp_path / "bad.npz").write_bytes(b"junk")
    with pytest.raises(DemoError, match="cannot read"):
        load_demos(tmp_path / "bad.npz")
    with pytest.raises(DemoError, match="action_mode=absolute"):
        make_planner_demos({**options, "action_mode": "delta"}, {}, n_scores=1)
    # --merge: two files of the same settings concatenate (parts recorded); other settings are refused
    from blend_rl.drum.planner_demonstrations import main, merge_demos

    assert main(["--merge", str(path), str(path), "--out", str(tmp_path / "m.npz")]) == 0
    merged = load_demos(tmp_path / "m.npz", options)
    assert len(merged["scores"]) == 2 and [p["scores"] for p in merged["meta"]["parts"]] == [1, 1]
    np.testing.assert_array_equal(merged["actions"][1], demos["actions"][0])
    assert merged["meta"]["parts"][0]["generator"]["random_duration_s"] == 1.5
    other = dict(demos, meta={**demos["meta"], "env": {**demos["meta"]["env"], "control_hz": 100.0}})
    save_demos(tmp_path / "o.npz", other)
    with pytest.raises(DemoError, match="other env settings"):
        merge_demos([path, tmp_path / "o.npz"])


def test_planner_demo_overrides_go_to_the_env_or_the_planner():
    from blend_rl.drum.planner_demonstrations import split_overrides

    env, planner = split_overrides(
        ["env.random_sustain_prob=1.0", "algo.follow_velocity=false", "seed=3", "+algo.timing_iterations=2"]
    )
    assert env == ["env.random_sustain_prob=1.0", "seed=3"]
    assert planner == ["algo.follow_velocity=false", "+algo.timing_iterations=2"]


@pytest.mark.slow
def test_subskill_demos_play_only_their_pad_and_keep_the_whole_score(tmp_path):
    from omegaconf import OmegaConf

    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.planner_demonstrations import DemoError, _one, make_planner_demos
    from blend_rl.drum.policy import make_drum_env
    from blend_rl.envs.drumkit.score import Note, Score

    options = drumkit_options(compose_config(["experiment=drum_sac"]).env)
    settings = OmegaConf.to_container(
        compose_config(["experiment=drum_trajopt", "algo.iterations=100", "algo.calibration_iterations=30"]).algo
    )
    notes = [[0.5, "snare", 100], [1.0, "tom", 100], [1.5, "snare", 90]]
    demo = _one((options, settings, notes, 0, ["snare"]))
    assert [int(n[1]) for n in demo["notes"]] == [0, 1, 0]  # the stored score keeps the tom note
    env = make_drum_env(options)
    score = Score(tuple(Note(t, p, v) for t, p, v in notes))
    env.reset(options={"score": score})
    for a in demo["actions"]:
        env.step(a)
    assert {h.pad for h in env.hits} == {"snare"}  # the tom note is ignored, the snare notes are played
    rest = _one((options, settings, [[0.5, "snare", 100]], 1, ["tom"]))  # nothing on the tom: rest throughout
    assert np.ptp(rest["actions"], axis=0).max() == 0.0 and rest["timing_mean_abs_ms"] is None
    with pytest.raises(DemoError, match=r"play_pads \['ride'\]: the kit's pads are \['snare', 'tom'\]"):
        make_planner_demos(options, settings, n_scores=1, play_pads=["ride"])


def test_demo_share_of_the_batch():
    from blend_rl.neural.demo_replay import online_batch_size

    assert online_batch_size(compose_config(["experiment=drum_sac"]).algo) == 192
    assert online_batch_size(compose_config(["experiment=drum_sac", "algo.demos=null"]).algo) == 256
    with pytest.raises(ValueError, match="demo_ratio=1.0 must be in"):
        online_batch_size(compose_config(["experiment=drum_sac", "algo.demo_ratio=1.0"]).algo)


def test_demo_limit_takes_the_first_demonstrations():
    from blend_rl.drum.planner_demonstrations import load_demos
    from blend_rl.neural.demo_replay import demo_buffer

    rb = demo_buffer(compose_config(["experiment=drum_sac", "algo.demo_limit=2"]))
    steps = [len(a) for a in load_demos(DEMOS)["actions"][:2]]
    assert len(rb) == sum(steps)  # every step of the first two performances, nothing else
    with pytest.raises(ValueError, match="demo_limit=0"):
        demo_buffer(compose_config(["experiment=drum_sac", "algo.demo_limit=0"]))


class _LinearValue:
    """A SoftValue with a known potential, Phi(s) = 0.1 * sum(s) (what ValueShaping reads of a sub-policy)."""

    alpha = 0.01

    def value(self, obs):
        return 0.1 * obs.sum(-1)

    def log_prob(self, obs, action):
        return torch.zeros(obs.shape[:-1])


def test_demonstrations_are_shaped_in_batched_passes(monkeypatch):
    """Env-side value shaping reaches the demonstrations too, applied to the replayed batch in chunks: every
    transition gets r + gamma (1 - terminated) Phi(s') - Phi(s) of its own raw reward, which it keeps."""
    import blend_rl.neural.demo_replay as demos_module
    from blend_rl.neural.demo_replay import demo_buffer
    from blend_rl.shaping.transform import ValueShaping

    monkeypatch.setattr(demos_module, "SHAPING_CHUNK", 100)  # several chunks, the last one partial
    cfg = compose_config(["experiment=drum_sac", "algo.demo_limit=1"])
    plain = demo_buffer(cfg)
    shaped = demo_buffer(cfg, transforms=[ValueShaping([_LinearValue()], gamma=float(cfg.algo.gamma))])
    p, s = plain.storage[: len(plain)], shaped.storage[: len(shaped)]
    assert torch.equal(s["observation"], p["observation"]) and torch.equal(s["action"], p["action"])
    assert torch.equal(s["next", "reward_raw"], p["next", "reward"])
    phi = 0.1 * p["observation"].sum(-1, keepdim=True)
    phi_next = 0.1 * p["next", "observation"].sum(-1, keepdim=True)
    not_done = (~p["next", "terminated"]).float()
    expected = p["next", "reward"] + float(cfg.algo.gamma) * not_done * phi_next - phi
    torch.testing.assert_close(s["next", "reward"], expected)
    assert not torch.equal(s["next", "reward"], p["next", "reward"])
