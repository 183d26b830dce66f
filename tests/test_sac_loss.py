"""LeanSACLoss: the same numbers as TorchRL's SACLoss (v2) it inherits from, for the same parameters and seed."""

import copy

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import SACLoss, ValueEstimators

from blend_rl.neural.losses import LeanSACLoss
from blend_rl.neural.networks import action_box, make_actor, make_qvalue

SIG = {
    "observation_key": "observation",
    "observation_dim": 11,
    "action_kind": "continuous",
    "action_dim": 3,
    "action_low": [-1.0, -2.0, -0.5],
    "action_high": [1.0, 2.0, 0.5],
}


def _losses(fixed_alpha: bool, loss_function: str, layer_norm: bool = False):
    torch.manual_seed(0)
    actor, q = make_actor(SIG, [32, 32], "tanh"), make_qvalue(SIG, [32, 32], "tanh", layer_norm)
    built = []
    for cls in (SACLoss, LeanSACLoss):
        loss = cls(
            copy.deepcopy(actor),
            copy.deepcopy(q),
            num_qvalue_nets=2,
            loss_function=loss_function,
            alpha_init=0.3,
            fixed_alpha=fixed_alpha,
            action_spec=action_box(SIG),
            deactivate_vmap=True,
        )
        loss.make_value_estimator(ValueEstimators.TD0, gamma=0.97)
        built.append(loss)
    built[1].load_state_dict(built[0].state_dict())
    return built


def _batch(n=64):
    g = torch.Generator().manual_seed(1)
    low, high = torch.tensor(SIG["action_low"]), torch.tensor(SIG["action_high"])
    return TensorDict(
        {
            "observation": torch.randn(n, 11, generator=g),
            "action": low + (high - low) * torch.rand(n, 3, generator=g),
            "next": TensorDict(
                {
                    "observation": torch.randn(n, 11, generator=g),
                    "reward": torch.randn(n, 1, generator=g),
                    "done": torch.zeros(n, 1, dtype=torch.bool),
                    # some terminations, some truncations (done without termination is not masked)
                    "terminated": torch.rand(n, 1, generator=g) < 0.3,
                },
                [n],
            ),
        },
        [n],
    )


@pytest.mark.parametrize("fixed_alpha", [True, False])
@pytest.mark.parametrize("loss_function,layer_norm", [("l2", False), ("smooth_l1", False), ("l2", True)])
def test_lean_sac_loss_equals_torchrl_sac_loss(fixed_alpha, loss_function, layer_norm):
    ref, lean = _losses(fixed_alpha, loss_function, layer_norm)
    if layer_norm:  # the Q-nets' LayerNorm parameters differ between nets (not their init), as after training
        with torch.no_grad():
            for loss in (ref, lean):
                for key, value in loss.qvalue_network_params.items(True, True):
                    value.add_(0.1 * torch.randn(value.shape, generator=torch.Generator().manual_seed(len(key))))
    batch = _batch()
    torch.manual_seed(5)
    out_ref = ref(batch.clone())
    torch.manual_seed(5)
    out_lean = lean(batch.clone())
    for key in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy"):
        torch.testing.assert_close(out_lean[key], out_ref[key], rtol=1e-6, atol=1e-6, msg=key)
    params_ref = [p for p in ref.parameters() if p.requires_grad]
    params_lean = [p for p in lean.parameters() if p.requires_grad]
    total_ref = out_ref["loss_actor"] + out_ref["loss_qvalue"] + out_ref["loss_alpha"]
    total_lean = out_lean["loss_actor"] + out_lean["loss_qvalue"] + out_lean["loss_alpha"]
    for g_ref, g_lean in zip(
        torch.autograd.grad(total_ref, params_ref, allow_unused=True),
        torch.autograd.grad(total_lean, params_lean, allow_unused=True),
        strict=True,
    ):
        if g_ref is None:
            assert g_lean is None
        else:
            torch.testing.assert_close(g_lean, g_ref, rtol=1e-5, atol=1e-6)


def test_lean_sac_loss_keeps_the_parents_state_dict_and_masks_termination_only():
    ref, lean = _losses(True, "l2")
    assert list(lean.state_dict()) == list(ref.state_dict())  # checkpoints and policy.pt are unchanged
    batch = _batch()
    batch.set(("next", "terminated"), torch.zeros(64, 1, dtype=torch.bool))
    batch.set(("next", "done"), torch.ones(64, 1, dtype=torch.bool))  # all truncated: still bootstrapped
    torch.manual_seed(3)
    a = lean(batch.clone())["loss_qvalue"]
    batch.set(("next", "terminated"), torch.ones(64, 1, dtype=torch.bool))
    torch.manual_seed(3)
    b = lean(batch.clone())["loss_qvalue"]
    assert not torch.allclose(a, b)


@pytest.mark.parametrize("layer_norm", [False, True])
def test_critic_loss_is_forwards_loss_qvalue_with_its_gradient(layer_norm):
    """The pre-training's critic-only loss: the same number and critic gradient as the full forward's term."""
    _, lean = _losses(True, "l2", layer_norm)
    batch = _batch()
    torch.manual_seed(7)
    full = lean(batch.clone())["loss_qvalue"]
    torch.manual_seed(7)
    alone = lean.critic_loss(batch.clone())
    assert list(alone.keys()) == ["loss_qvalue"]
    torch.testing.assert_close(alone["loss_qvalue"], full, rtol=0, atol=0)
    params = list(lean.qvalue_network_params.values(True, True))
    for g_full, g_alone in zip(
        torch.autograd.grad(full, params), torch.autograd.grad(alone["loss_qvalue"], params), strict=True
    ):
        torch.testing.assert_close(g_alone, g_full, rtol=0, atol=0)


def test_log_prob_is_the_actors_distribution_log_prob():
    """Behaviour cloning reads LeanSACLoss.log_prob: the TorchRL actor's own distribution, without the tensordict."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    _, lean = _losses(True, "l2")
    batch = _batch()
    action = batch["action"].clamp(-0.999, 0.999)
    with set_exploration_type(ExplorationType.RANDOM):
        dist = lean.actor_network.get_dist(batch.select("observation").clone(False))
    torch.testing.assert_close(lean.log_prob(batch["observation"], action), dist.log_prob(action), rtol=0, atol=0)


@pytest.mark.parametrize("layer_norm", [False, True])
def test_q_min_is_the_minimum_of_q_all_with_its_action_gradient(layer_norm):
    """The lean loss's min over the Q-nets (torch.minimum): the numbers and action gradient of stack-then-min."""
    _, lean = _losses(True, "l2", layer_norm)
    with torch.no_grad():  # two different nets (they start as copies of one)
        for value in lean.qvalue_network_params.values(True, True):
            value[1].add_(0.3 * torch.randn(value[1].shape, generator=torch.Generator().manual_seed(2)))
    batch = _batch()
    obs = batch["observation"]
    for params in (lean.qvalue_network_params, lean._q_slices(lean.qvalue_network_params, detach=True)):
        a1 = batch["action"].clone().requires_grad_(True)
        a2 = batch["action"].clone().requires_grad_(True)
        q1 = lean._q_min(params, obs, a1)
        q2 = lean._q_all(params, obs, a2).min(0)[0]
        torch.testing.assert_close(q1, q2, rtol=0, atol=0)
        q1.sum().backward()
        q2.sum().backward()
        torch.testing.assert_close(a1.grad, a2.grad, rtol=0, atol=0)
