"""ValueShaping follows TorchRL's transform test contract: no env, in Compose, in a real env, serial and parallel
envs, on a replay buffer, check_env_specs; plus the shaping numbers themselves."""

import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, GymEnv, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs
from torchrl.modules import TanhNormal

from blend_rl.shaping.transform import DiscreteSoftQValue, SACSoftValue, ValueShaping

torch.set_num_threads(1)
GAMMA = 0.9
OBS, ACT = 3, 1  # Pendulum-v1


class Actor(nn.Module):
    def __init__(self, seed):
        super().__init__()
        torch.manual_seed(seed)
        self.net = nn.Linear(OBS, 2 * ACT)

    def forward(self, obs):
        loc, scale = self.net(obs).chunk(2, -1)
        return TanhNormal(loc, nn.functional.softplus(scale) + 1e-3)


class Critic(nn.Module):
    def __init__(self, seed):
        super().__init__()
        torch.manual_seed(seed)
        self.net = nn.Linear(OBS + ACT, 1)

    def forward(self, obs, action):
        return self.net(torch.cat([obs, action], -1))[..., 0]


def sac_value(seed, k=8):
    return SACSoftValue(Actor(seed), Critic(seed + 100), alpha=0.2, n_samples=k, action_dim=ACT, seed=seed)


def shaping(mode="value"):
    zero = sac_value(9) if mode == "value_corrected" else None
    return ValueShaping([sac_value(1), sac_value(2)], gamma=GAMMA, mode=mode, zero_value=zero)


def transitions(n=5, terminated=None):
    g = torch.Generator().manual_seed(0)
    term = torch.zeros(n, 1, dtype=torch.bool) if terminated is None else terminated
    return TensorDict(
        {
            "observation": torch.randn(n, OBS, generator=g),
            "action": torch.rand(n, ACT, generator=g) * 2 - 1,
            "next": {
                "observation": torch.randn(n, OBS, generator=g),
                "reward": torch.randn(n, 1, generator=g),
                "terminated": term,
                "truncated": torch.ones(n, 1, dtype=torch.bool),
            },
        },
        batch_size=[n],
    )


def expected(t, td):
    phi = t.potential(td["observation"])[:, None]
    phi_next = t.potential(td["next", "observation"])[:, None]
    return td["next", "reward"] + GAMMA * (~td["next", "terminated"]).float() * phi_next - phi


def test_no_env_numbers_and_truncation():
    t = shaping()
    td = transitions()
    want = expected(t, td)
    out = t(td.clone())
    assert torch.allclose(out["next", "reward"], want)
    assert torch.equal(out["next", "reward_raw"], td["next", "reward"])
    # truncated=True everywhere but terminated=False: Phi(s') bootstrapped; terminated: Phi(s') dropped
    done = transitions(terminated=torch.ones(5, 1, dtype=torch.bool))
    out = t(done.clone())
    assert torch.allclose(out["next", "reward"], done["next", "reward"] - t.potential(done["observation"])[:, None])
    # applying it twice to one sample does not shape twice
    twice = t(t(td.clone()))
    assert torch.allclose(twice["next", "reward"], want)


def test_in_compose():
    t = shaping()
    td = transitions()
    assert torch.allclose(Compose(t)(td.clone())["next", "reward"], expected(t, td))


def test_value_corrected_and_log_policy():
    t = shaping("value_corrected")
    obs = transitions()["observation"]
    plain = sum(p.value(obs) for p in t._subpolicies)
    assert torch.allclose(t.potential(obs), plain - 1 * t._zero_value.value(obs))
    lp = shaping("log_policy")
    td = transitions()
    out = lp(td.clone())
    bonus = sum(p.alpha * p.log_prob(td["observation"], td["action"]) for p in lp._subpolicies)
    assert torch.allclose(out["next", "reward"][:, 0], bonus)
    with pytest.raises(ValueError, match="valid modes"):
        ValueShaping([sac_value(1)], gamma=0.9, mode="valu")
    with pytest.raises(ValueError, match="valid modes"):
        ValueShaping([sac_value(1)], gamma=0.9, mode="q_advantage")
    with pytest.raises(ValueError, match="zero_value"):
        ValueShaping([sac_value(1)], gamma=0.9, mode="value_corrected")


def test_advantage_is_the_critics_soft_advantage_and_ignores_the_reward():
    t = shaping("advantage")
    td = transitions()
    out = t(td.clone())
    obs, act = td["observation"], td["action"]
    want = sum(p.q_fn(obs, act) - p.value(obs) for p in t._subpolicies)
    assert torch.allclose(out["next", "reward"][:, 0], want, atol=1e-6)
    assert torch.equal(out["next", "shaping", "advantage"], out["next", "reward"])
    assert torch.equal(out["next", "reward_raw"], td["next", "reward"])
    other = td.clone()
    other["next", "reward"] = other["next", "reward"] + 5.0  # the reward is replaced, not shaped
    assert torch.allclose(t(other)["next", "reward"], out["next", "reward"])


def test_advantage_equals_log_policy_for_boltzmann_subpolicies():
    # A discrete soft-Q sub-policy is the Boltzmann policy of its Q: Q - V = alpha log pi to rounding, which is the
    # identity the mode relies on and which SAC actors only approximate.
    tables = [torch.randn(4, 6, generator=torch.Generator().manual_seed(s)) for s in (1, 2)]
    subs = [DiscreteSoftQValue(lambda o, w=w: o @ w, alpha=0.3) for w in tables]
    td = TensorDict(
        {
            "observation": torch.randn(7, 4, generator=torch.Generator().manual_seed(3)),
            "action": torch.tensor([0, 5, 2, 3, 1, 4, 0]),
            "next": {
                "observation": torch.randn(7, 4),
                "reward": torch.zeros(7, 1),
                "terminated": torch.zeros(7, 1, dtype=torch.bool),
            },
        },
        batch_size=[7],
    )
    adv = ValueShaping(subs, gamma=GAMMA, mode="advantage")(td.clone())["next", "reward"]
    lp = ValueShaping(subs, gamma=GAMMA, mode="log_policy")(td.clone())["next", "reward"]
    assert torch.allclose(adv, lp, atol=1e-5)
    one_hot = td.clone()
    one_hot["action"] = torch.nn.functional.one_hot(td["action"], 6)
    assert torch.allclose(ValueShaping(subs, gamma=GAMMA, mode="advantage")(one_hot)["next", "reward"], adv)


@pytest.mark.parametrize("high", [1.0, 2.0])
def test_log_prob_of_squashed_actions_matches_the_distribution_on_any_box(high):
    # Pusher's box is [-2, 2]: TorchRL's TanhNormal is tanh then an affine map, and actions beyond +-1 must be
    # scored where they are (a clamp to +-1 before inverting the affine map would score them as +-1).
    def actor(obs):
        loc, scale = torch.tensor([[0.3, -0.5]]).expand(len(obs), 2), torch.tensor([[0.8, 0.4]]).expand(len(obs), 2)
        return TanhNormal(loc, scale, low=-high * torch.ones(2), high=high * torch.ones(2))

    value = SACSoftValue(actor, lambda o, a: a.sum(-1), alpha=0.2, n_samples=4, action_dim=2)
    obs = torch.zeros(3, OBS)
    action = torch.tensor([[0.9, -0.2], [-0.97, 0.5], [0.1, 0.95]]) * high
    assert torch.allclose(value.log_prob(obs, action), actor(obs).log_prob(action), atol=1e-5)
    edge = value.log_prob(obs, torch.full((3, 2), high))  # on the box's edge: finite, not nan / inf
    assert torch.isfinite(edge).all()


def test_subpolicies_are_frozen_and_not_in_state_dict():
    t = shaping()
    assert list(t.parameters()) == []
    assert not any("net" in k for k in t.state_dict())
    td = transitions()
    assert not t(td.clone())["next", "reward"].requires_grad


def test_sac_value_is_deterministic_per_state_and_matches_monte_carlo():
    v = sac_value(3, k=4000)
    obs = torch.randn(6, OBS)
    a, b = v.value(obs), v.value(obs)
    assert torch.equal(a, b)
    perm = torch.randperm(6)
    assert torch.allclose(v.value(obs[perm]), a[perm])
    # Monte Carlo with independent samples agrees with the fixed-noise estimate
    dist = v.dist_fn(obs)
    acts = dist.sample((4000,))
    mc = (v.q_fn(obs.expand(4000, *obs.shape), acts) - v.alpha * dist.log_prob(acts)).mean(0)
    assert torch.allclose(a, mc, atol=0.05)
    # log_prob of an action inverts the squashing consistently with the distribution's own log_prob
    act = dist.sample()
    assert torch.allclose(v.log_prob(obs, act), dist.log_prob(act), atol=1e-3)


def test_discrete_soft_q_value():
    q = torch.tensor([[0.0, -50.0, -1000.0]])
    v = DiscreteSoftQValue(lambda obs: q.expand(obs.shape[0], 3), alpha=0.01)
    obs = torch.zeros(1, 2)
    assert v.value(obs).item() == pytest.approx(0.01 * math.log(1 + math.exp(-5000) + math.exp(-100000)))
    assert v.log_prob(obs, torch.tensor([2])).item() == pytest.approx(-100000.0)  # finite: log-softmax
    assert v.log_prob(obs, torch.tensor([[0, 0, 1]])).item() == pytest.approx(-100000.0)  # one-hot


def make_env():
    return GymEnv("Pendulum-v1")


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["single", "serial", "parallel"])
def test_in_env_check_specs_and_numbers(kind):
    if kind == "single":
        base = make_env()
    elif kind == "serial":
        base = SerialEnv(2, make_env)
    else:
        base = ParallelEnv(2, make_env, mp_start_method="spawn")
    env = TransformedEnv(base, shaping())
    try:
        check_env_specs(env)
        env.set_seed(0)
        roll = env.rollout(6)
        t = env.transform
        want = (
            roll["next", "reward_raw"]
            + GAMMA * (~roll["next", "terminated"]).float() * t.potential(roll["next", "observation"])[..., None]
            - t.potential(roll["observation"])[..., None]
        )
        assert torch.allclose(roll["next", "reward"], want, atol=1e-5)
        assert torch.allclose(roll["next", "shaping", "phi_next"][..., 0], t.potential(roll["next", "observation"]))
    finally:
        env.close()


def test_replay_buffer_gives_the_same_numbers_as_the_env():
    env = TransformedEnv(make_env(), shaping())
    env.set_seed(1)
    roll = env.rollout(20)
    env.close()
    stored = roll.clone()
    stored["next", "reward"] = stored["next", "reward_raw"]  # what an unshaped env would have stored
    del stored["next", "reward_raw"]
    del stored["next", "shaping"]
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=20)
    rb.append_transform(shaping())
    rb.extend(stored)
    sample = rb.sample()
    idx = sample["index"] if "index" in sample.keys() else None
    assert idx is not None
    assert torch.allclose(sample["next", "reward"], roll["next", "reward"][idx], atol=1e-5)


def test_stacked_mlp_equals_its_networks_with_and_without_layer_norm():
    """The batched pass behind FusedSACPotential runs each network's own weights (LayerNorm critics included)."""
    from blend_rl.neural.networks import mlp
    from blend_rl.shaping.transform import _StackedMLP

    torch.manual_seed(0)
    for layer_norm in (False, True):
        nets = [mlp(5, 3, [16, 16], "relu", layer_norm) for _ in range(3)]
        with torch.no_grad():
            for net in nets:
                for p in net.parameters():
                    p.add_(0.2 * torch.randn_like(p))  # LayerNorm affine parameters away from their init
        x = torch.randn(3, 7, 5)
        expected = torch.stack([net(x[i]) for i, net in enumerate(nets)])
        torch.testing.assert_close(_StackedMLP(nets)(x), expected, rtol=1e-5, atol=1e-5)
