"""Weighted and faded potentials for the neural learners (shaping.weights, shaping.scale_fade through ValueShaping):
Phi = sum_i beta_i V_i (value_corrected: - (sum_i beta_i - 1) V_0) with the tabular numbers, the fused SAC pass with
the same weights, the fade to the identity at its end (env and replay side), a run whose sampled rewards are the raw
ones once faded, and the refusals."""

import re

import pytest
import torch
from conftest import TINY_PUSHER, compose_config, frozen_policy
from omegaconf import OmegaConf
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensordict import TensorDict

from blend_rl.neural.networks import StateActionMLP, make_actor
from blend_rl.run import BlendError, run
from blend_rl.shaping import potentials
from blend_rl.shaping.factory import check_neural_options, fused_potential, make_value_shaping
from blend_rl.shaping.transform import DiscreteSoftQValue, PotentialFade, ValueShaping

torch.set_num_threads(1)
TINY = list(TINY_PUSHER)
S, A, ALPHA, GAMMA = 7, 3, 0.4, 0.9


def tables(seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(2, S, A, generator=g, dtype=torch.float64), torch.randn(S, A, generator=g, dtype=torch.float64)


def soft_values(sub_q, zero_q):
    """The tables as neural soft values of one-hot observations (exact V = alpha logsumexp(Q / alpha))."""
    vals = [DiscreteSoftQValue(lambda obs, t=t: obs.to(t.dtype) @ t, ALPHA) for t in sub_q]
    return vals, DiscreteSoftQValue(lambda obs: obs.to(zero_q.dtype) @ zero_q, ALPHA)


def transitions(n=16, seed=1):
    g = torch.Generator().manual_seed(seed)
    s, s2 = torch.randint(0, S, (n,), generator=g), torch.randint(0, S, (n,), generator=g)
    eye = torch.eye(S, dtype=torch.float64)
    reward = torch.randn(n, 1, generator=g, dtype=torch.float64)
    terminated = torch.rand(n, 1, generator=g) < 0.3
    return s, s2, eye[s], eye[s2], torch.zeros(n, dtype=torch.long), reward, terminated


@pytest.mark.parametrize("mode", ["value", "value_corrected"])
def test_constant_weights_scale_each_subpolicys_term_as_the_tabular_potential(mode):
    """The neural Phi with beta = [0.5, 2] is the tabular potentials.potential with the same weights, and the shaped
    reward is r + sum_i beta_i (gamma V_i(s') - V_i(s)) (value_corrected: minus 1.5 times V_0's term)."""
    sub_q, zero_q = tables()
    vals, zero = soft_values(sub_q, zero_q)
    beta = [0.5, 2.0]
    shaping = ValueShaping(vals, gamma=GAMMA, mode=mode, zero_value=zero, weights=beta)
    s, s2, obs, obs2, act, reward, terminated = transitions()
    table = potentials.potential(mode, sub_q, ALPHA, zero_q, torch.tensor(beta, dtype=torch.float64))
    torch.testing.assert_close(shaping.potential(torch.eye(S, dtype=torch.float64)), table)
    shaped, extras = shaping.shape(obs, act, obs2, reward, terminated)
    cont = (~terminated).to(reward.dtype)

    def term(v):
        return GAMMA * cont * v.value(obs2).reshape(-1, 1) - v.value(obs).reshape(-1, 1)

    expected = reward + beta[0] * term(vals[0]) + beta[1] * term(vals[1])
    if mode == "value_corrected":
        expected = expected - (sum(beta) - 1) * term(zero)
    torch.testing.assert_close(shaped, expected)
    torch.testing.assert_close(extras["term"], expected - reward)
    # weights of 1 are the unweighted potential
    plain = ValueShaping(vals, gamma=GAMMA, mode=mode, zero_value=zero)
    ones = ValueShaping(vals, gamma=GAMMA, mode=mode, zero_value=zero, weights=[1.0, 1.0])
    torch.testing.assert_close(
        plain.shape(obs, act, obs2, reward, terminated)[0], ones.shape(obs, act, obs2, reward, terminated)[0]
    )


def sac_policy(seed, sig):
    torch.manual_seed(seed)
    actor = make_actor(sig, [8], "relu").eval().requires_grad_(False)
    q_nets = [StateActionMLP(sig["observation_dim"], sig["action_dim"], [8], "relu") for _ in range(2)]
    return frozen_policy("sac", sig, q_nets, actor=actor)


def test_fused_sac_potential_with_weights_equals_the_per_network_sum():
    """value_corrected with beta = [0.25, 3]: the fused pass (coefficients beta_i and -(sum beta - 1)) gives the same
    Phi as ValueShaping's per-network sum."""
    sig = {
        "observation_key": "observation",
        "observation_dim": 4,
        "action_kind": "continuous",
        "action_dim": 2,
        "action_low": [-1.0, -1.0],
        "action_high": [1.0, 1.0],
        "n_actions": None,
    }
    pols = [sac_policy(i, sig) for i in range(3)]
    beta = [0.25, 3.0]
    fused = fused_potential(pols, beta + [-(sum(beta) - 1.0)], 4)
    assert fused is not None
    slow = ValueShaping(
        [p.soft_value(4) for p in pols[:2]],
        gamma=0.99,
        mode="value_corrected",
        zero_value=pols[2].soft_value(4),
        weights=beta,
    )
    obs = torch.randn(5, 4)
    torch.testing.assert_close(fused(obs), slow.potential(obs), rtol=1e-5, atol=1e-5)


def test_the_fade_reaches_zero_at_its_end_and_shaping_is_then_the_identity():
    sub_q, zero_q = tables(2)
    vals, zero = soft_values(sub_q, zero_q)
    fade = PotentialFade(10, 30)
    shaping = ValueShaping(vals, gamma=GAMMA, mode="value_corrected", zero_value=zero, weights=[0.5, 1.0], fade=fade)
    s, s2, obs, obs2, act, reward, terminated = transitions()
    full = shaping.shape(obs, act, obs2, reward, terminated)[0] - reward
    assert [fade.at_frames(x) for x in (0, 10, 20, 25)] == [1.0, 1.0, 0.5, 0.25]
    torch.testing.assert_close(shaping.shape(obs, act, obs2, reward, terminated)[0], reward + 0.25 * full)
    for frames in (30, 10**6):
        assert fade.at_frames(frames) == 0.0 and shaping.scale == 0.0
        shaped, extras = shaping.shape(obs, act, obs2, reward, terminated)
        assert torch.equal(shaped, reward) and all(not v.any() for v in extras.values())
    # the replay side (forward on a sampled batch) is the identity too, and stays so when applied twice
    batch = TensorDict(
        {
            "observation": obs,
            "action": act,
            "next": {"observation": obs2, "reward": reward.clone(), "terminated": terminated},
        },
        [len(reward)],
    )
    shaping(batch)
    shaping(batch)
    assert torch.equal(batch["next", "reward"], reward) and torch.equal(batch["next", "reward_raw"], reward)
    # a copy of the transform (TorchRL clones transforms shallowly) follows the same fade
    fade.at_frames(20)
    assert shaping.clone().scale == 0.5


def test_an_env_side_fade_rescales_every_sample_to_the_scale_of_now():
    """Transitions shaped in the env at scales 1, 0.5 and 0 (their terms and scales stored): FadeOnSample gives each
    the scale of now, through rb.sample() and through LeanSampler alike; at 0 every reward is the raw one."""
    from blend_rl.neural.replay import LeanSampler, make_replay_buffer
    from blend_rl.shaping.transform import FadeOnSample

    sub_q, zero_q = tables(3)
    vals, zero = soft_values(sub_q, zero_q)
    fade = PotentialFade(10, 30)
    shaping = ValueShaping(vals, gamma=GAMMA, mode="value_corrected", zero_value=zero, fade=fade)
    s, s2, obs, obs2, act, reward, terminated = transitions()
    full = shaping.shape(obs, act, obs2, reward, terminated)[0] - reward  # the term at scale 1
    rows = []
    for frames in (0, 20, 40):  # collected at scales 1, 0.5, 0
        fade.at_frames(frames)
        shaped, extras = shaping.shape(obs, act, obs2, reward, terminated)
        assert torch.equal(extras["scale"], torch.full_like(reward, fade.scale))
        nxt = {"observation": obs2, "reward": shaped, "reward_raw": reward, "terminated": terminated}
        nxt.update(done=terminated, shaping=extras)
        rows.append(TensorDict({"observation": obs, "action": act, "next": nxt}, [len(reward)]))
    data = torch.cat(rows)
    # the rows themselves: scale_now * the scale-1 term where collected at scale > 0, the raw reward where at 0
    fade.at_frames(25)
    rescaled = FadeOnSample(fade)(data.clone())["next", "reward"]
    torch.testing.assert_close(rescaled[:32], (reward + 0.25 * full).repeat(2, 1))
    assert torch.equal(rescaled[32:], reward)
    # sampled batches, from the buffer's sample() and from the lean sampler, are rescaled the same way
    rb = make_replay_buffer(OmegaConf.create({"buffer_size": 48, "batch_size": 24, "frames": 48}))
    rb.append_transform(FadeOnSample(fade))
    rb.extend(data)
    assert LeanSampler.applies(rb)
    lean = LeanSampler(rb)
    for frames in (15, 30):
        scale = fade.at_frames(frames)
        for batch in (rb.sample(), lean()):
            nxt = batch["next"]
            then, raw = nxt["shaping", "scale"], nxt["reward_raw"]
            want = torch.where(then > 0, raw + scale / then.clamp_min(1e-12) * nxt["shaping", "term"], raw)
            torch.testing.assert_close(nxt["reward"], want)
            if scale == 0.0:
                assert torch.equal(nxt["reward"], raw)


def test_wrong_weight_counts_and_misplaced_options_are_refused_in_one_line(tmp_path):
    cfg = compose_config(TINY + ["shaping=value", "shaping.subpolicies=[a,b]", "shaping.weights=[1.0,2.0,3.0]"])
    count = (
        "shaping.weights=[1.0, 2.0, 3.0] has 3 entries for 2 sub-policies: give one per sub-policy, in "
        "env.subrewards order"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(count)}$"):  # before any sub-policy is loaded
        make_value_shaping(cfg, env_signature=None, load_policy=None)
    with pytest.raises(BlendError, match=f"^{re.escape(count)}$"):
        run(cfg, run_dir=tmp_path / "run")
    q_init = (
        "shaping.scale_fade=[0, 100] applies to the potentials ['value', 'value_corrected'], but "
        "shaping.modes=['q_init']: use one of them, or drop shaping.scale_fade (null)"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(q_init)}$"):
        check_neural_options(OmegaConf.create({"modes": ["q_init"], "scale_fade": [0, 100]}))
    with pytest.raises(ValueError, match=r"^shaping.scale_fade=\[100.0, 10.0\]: need 0 <= start <= end$"):
        check_neural_options(OmegaConf.create({"modes": ["value"], "scale_fade": [100, 10]}))
    multi = compose_config(
        TINY
        + ["shaping=value", "shaping.subpolicies=[a,b]", "shaping.scale_fade=[0,100]"]
        + ["collector.num_workers=2", "collector.frames_per_batch=20"]
    )
    with pytest.raises(ValueError, match=r"^shaping.scale_fade with shaping.where=env needs the single-process"):
        make_value_shaping(multi, env_signature=None, load_policy=None)
    with pytest.raises(ValueError, match="weights for 2 sub-policies"):
        ValueShaping(soft_values(*tables())[0], gamma=0.9, weights=[1.0])
    with pytest.raises(ValueError, match="apply to the potentials value and value_corrected, not log_policy"):
        ValueShaping(soft_values(*tables())[0], gamma=0.9, mode="log_policy", weights=[1.0, 1.0])


@pytest.mark.slow
@pytest.mark.parametrize("where", ["replay", "env"])
def test_a_faded_weighted_run_samples_raw_rewards_once_the_fade_has_ended(tmp_path, where):
    """shaping=value with weights [0.5, 1] faded over [0, 100] frames, shaped on replay or in the env: the logged
    scale falls to 0 and, after the end, every sampled batch's reward is the raw reward (the shaping is the identity;
    in the env too, where the buffer still holds transitions shaped before the end: FadeOnSample)."""
    for name in ("reach", "push"):
        run(compose_config(TINY + [f"env.subreward={name}"]), run_dir=tmp_path / name)
    over = TINY + [
        "shaping=value",
        f"shaping.subpolicies=[{tmp_path / 'reach'},{tmp_path / 'push'}]",
        f"shaping.where={where}",
        "shaping.weights=[0.5,1.0]",
        "shaping.scale_fade=[0,100]",
    ]
    metrics = run(compose_config(over), run_dir=tmp_path / "run")
    assert metrics["status"] == "completed"
    acc = EventAccumulator(str(tmp_path / "run"), size_guidance={"scalars": 0})
    acc.Reload()
    scale = {e.step: e.value for e in acc.Scalars("shaping/potential_scale")}
    assert scale[80] == pytest.approx(0.2) and scale[120] == 0.0 and scale[160] == 0.0
    raw = {e.step: e.value for e in acc.Scalars("shaping/reward_raw_mean")}
    shaped = {e.step: e.value for e in acc.Scalars("shaping/reward_mean")}
    assert shaped[120] == raw[120] and shaped[160] == raw[160]  # faded out: the identity
    assert shaped[80] != raw[80]  # before: shaped


def test_the_collectors_env_side_shaping_follows_the_fade():
    """shaping.where=env: the ValueShaping inside the collector's env is moved by the same PotentialFade the loop
    moves (TorchRL builds the env around the transform: the fade object is shared, not copied)."""
    from blend_rl.neural.collectors import make_collector
    from blend_rl.neural.envs import env_signature, make_env

    cfg = compose_config(TINY + ["algo.init_random_frames=0"])
    probe = make_env(cfg.env)
    sig = env_signature(probe)
    probe.close()
    pols = [sac_policy(i, sig) for i in range(2)]
    fade = PotentialFade(0, 100)
    shaping = ValueShaping([p.soft_value(2) for p in pols], gamma=0.99, weights=[0.5, 1.0], fade=fade)
    actor = make_actor(sig, [8], "relu")
    collector = make_collector(cfg, actor, transforms=[shaping], frames_done=0, seed=0)
    try:
        batches = iter(collector)
        fade.at_frames(50)
        half = next(batches)
        fade.at_frames(100)
        off = next(batches)
    finally:
        collector.shutdown()
    assert half["next", "shaping", "term"].abs().sum() > 0
    assert not off["next", "shaping", "term"].any()
    assert torch.equal(off["next", "reward"], off["next", "reward_raw"])
