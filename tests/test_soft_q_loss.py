"""SoftQLoss: the soft Bellman target, masking on termination only (truncation bootstraps), target updates, the
Boltzmann policy; and the same truncation rule in TorchRL's SACLoss as the loop configures it."""

import math

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from blend_rl.neural.losses import BoltzmannPolicy, SoftQLoss, make_algorithm, soft_value

torch.set_num_threads(1)

N_OBS, N_ACT = 3, 4


class FixedQ(nn.Module):
    """Q(s, .) = s @ W with a known W (a linear map without bias)."""

    def __init__(self, weight):
        super().__init__()
        self.linear = nn.Linear(N_OBS, N_ACT, bias=False)
        with torch.no_grad():
            self.linear.weight.copy_(weight)

    def forward(self, obs):
        return self.linear(obs)


def qnet(weight=None):
    weight = torch.arange(N_ACT * N_OBS, dtype=torch.float32).reshape(N_ACT, N_OBS) / 10 if weight is None else weight
    return TensorDictModule(FixedQ(weight), in_keys=["observation"], out_keys=["action_value"])


def batch(terminated, truncated, reward=1.0):
    B = len(terminated)
    torch.manual_seed(0)
    term = torch.tensor(terminated).reshape(B, 1)
    trunc = torch.tensor(truncated).reshape(B, 1)
    return TensorDict(
        {
            "observation": torch.randn(B, N_OBS),
            "action": torch.arange(B) % N_ACT,
            ("next", "observation"): torch.randn(B, N_OBS),
            ("next", "reward"): torch.full((B, 1), reward),
            ("next", "terminated"): term,
            ("next", "truncated"): trunc,
            ("next", "done"): term | trunc,
        },
        [B],
    )


def test_soft_bellman_target_matches_the_formula():
    alpha, gamma = 0.5, 0.9
    loss = SoftQLoss(qnet(), alpha=alpha, gamma=gamma)
    data = batch([False, True, False], [False, False, True])
    out = loss(data.clone())
    w = torch.arange(N_ACT * N_OBS, dtype=torch.float32).reshape(N_ACT, N_OBS) / 10
    q = data["observation"] @ w.T
    q_sa = q.gather(-1, data["action"].unsqueeze(-1)).squeeze(-1)
    v_next = alpha * torch.logsumexp((data["next", "observation"] @ w.T) / alpha, -1)
    target = 1.0 + gamma * torch.tensor([1.0, 0.0, 1.0]) * v_next  # row 1 terminated, row 2 only truncated
    assert out["loss_qvalue"].item() == pytest.approx(((q_sa - target) ** 2).mean().item(), rel=1e-5)
    assert set(out.keys()) == {"loss_qvalue", "alpha", "entropy", "q_mean", "td_abs"}
    assert 0.0 < out["entropy"].item() < math.log(N_ACT) + 1e-6


def test_truncation_bootstraps_and_termination_masks():
    loss = SoftQLoss(qnet(), alpha=0.2, gamma=0.99)
    running = loss(batch([False], [False]))["loss_qvalue"]
    truncated = loss(batch([False], [True]))["loss_qvalue"]  # done=True, terminated=False: time limit
    terminated = loss(batch([True], [False]))["loss_qvalue"]
    assert truncated.item() == running.item()
    assert terminated.item() != running.item()


def test_soft_value_is_alpha_logsumexp():
    q = torch.tensor([[1.0, 2.0, 3.0]])
    assert soft_value(q, 0.5).item() == pytest.approx(0.5 * math.log(sum(math.exp(x / 0.5) for x in (1, 2, 3))))
    # alpha -> 0 recovers the hard max
    assert soft_value(q, 1e-3).item() == pytest.approx(3.0, abs=1e-2)


def test_gradients_reach_only_the_online_net_and_soft_update_moves_the_target():
    cfg = OmegaConf.create(
        dict(
            name="soft_q",
            alpha=0.2,
            gamma=0.9,
            hidden=[8],
            activation="relu",
            loss_function="l2",
            tau=0.5,
            prioritized=False,
            lr=0.1,
            explore_temperature=None,
        )
    )
    algo = make_algorithm(
        cfg, {"observation_key": "observation", "observation_dim": N_OBS, "action_kind": "discrete", "n_actions": N_ACT}
    )
    target_before = algo.loss.target_qvalue_network_params.clone()
    out = algo.loss(batch([False, False], [False, False]))
    out["loss_qvalue"].backward()
    assert all(p.grad is not None for p in algo.loss.qvalue_network_params.values(True, True))
    assert not any(t.requires_grad for t in algo.loss.target_qvalue_network_params.values(True, True))
    algo.optimizers["qvalue"].step()
    algo.target_updater.step()
    moved = [
        (a - b).abs().sum().item()
        for a, b in zip(
            algo.loss.target_qvalue_network_params.values(True, True), target_before.values(True, True), strict=True
        )
    ]
    assert sum(moved) > 0
    # the collector's policy shares the online weights (no copy to keep in sync in one process)
    assert any(p is q for p in algo.policy.parameters() for q in algo.loss.qvalue_network_params.values(True, True))


def test_boltzmann_policy_samples_softmax_and_is_greedy_when_deterministic():
    torch.manual_seed(0)
    policy = BoltzmannPolicy(qnet(), temperature=1.0)
    obs = torch.tensor([[1.0, 0.0, 0.0]]).expand(20_000, N_OBS)
    with set_exploration_type(ExplorationType.RANDOM):
        actions = policy(TensorDict({"observation": obs}, [20_000]))["action"]
    q = obs[0] @ (torch.arange(N_ACT * N_OBS, dtype=torch.float32).reshape(N_ACT, N_OBS) / 10).T
    freq = torch.bincount(actions, minlength=N_ACT).float() / len(actions)
    assert torch.allclose(freq, torch.softmax(q, -1), atol=0.02)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        greedy = policy(TensorDict({"observation": obs[:5]}, [5]))["action"]
    assert (greedy == q.argmax()).all()


def test_sac_loss_bootstraps_through_truncation_too():
    """The loop's SACLoss (TD0 estimator) masks by ("next", "terminated") only."""
    cfg = OmegaConf.create(
        dict(
            name="sac",
            alpha=0.2,
            gamma=0.99,
            hidden=[8],
            activation="relu",
            loss_function="l2",
            tau=0.005,
            prioritized=False,
            learn_alpha=False,
            target_entropy=None,
            min_alpha=None,
            num_qvalue_nets=2,
            actor_lr=1e-3,
            critic_lr=1e-3,
            alpha_lr=1e-3,
        )
    )
    sig = {
        "observation_key": "observation",
        "observation_dim": N_OBS,
        "action_kind": "continuous",
        "action_dim": 2,
        "action_low": [-1.0, -1.0],
        "action_high": [1.0, 1.0],
    }
    algo = make_algorithm(cfg, sig)

    def q_loss(terminated, truncated):
        data = batch([terminated], [truncated])
        data["action"] = torch.zeros(1, 2)
        torch.manual_seed(1)  # same actor sample at s' in every call
        return algo.loss(data)["loss_qvalue"].item()

    assert q_loss(False, True) == q_loss(False, False)
    assert q_loss(True, False) != q_loss(False, False)


def test_loss_rejects_bad_settings():
    with pytest.raises(ValueError, match="loss_function"):
        SoftQLoss(qnet(), alpha=0.1, gamma=0.9, loss_function="huber")
    with pytest.raises(ValueError, match="alpha must be > 0"):
        SoftQLoss(qnet(), alpha=0.0, gamma=0.9)
    cfg = OmegaConf.create(
        dict(
            name="soft_q",
            alpha=0.2,
            gamma=0.9,
            hidden=[8],
            activation="relu",
            loss_function="l2",
            tau=0.5,
            prioritized=True,
            lr=0.1,
            explore_temperature=None,
        )
    )
    sig = {"observation_key": "observation", "observation_dim": N_OBS, "action_kind": "discrete", "n_actions": N_ACT}
    with pytest.raises(ValueError, match="prioritized replay needs its C\\+\\+ extension"):
        make_algorithm(cfg, sig)
    cfg.prioritized = False
    cfg.name = "sac"
    with pytest.raises(ValueError, match="algo=sac needs a continuous action space"):
        make_algorithm(
            OmegaConf.merge(
                cfg,
                {
                    "learn_alpha": False,
                    "target_entropy": None,
                    "min_alpha": None,
                    "num_qvalue_nets": 2,
                    "actor_lr": 1e-3,
                    "critic_lr": 1e-3,
                    "alpha_lr": 1e-3,
                },
            ),
            sig,
        )
