"""The lean SAC hot path (LeanSampler, LeanSACLoss, ForeachSoftUpdate, fused Adam) against TorchRL's reference path
(``rb.sample()``, ``SACLoss``, ``SoftUpdate``): the same batches, and the same parameters after several updates."""

import copy

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, RandomSampler, TensorDictReplayBuffer
from torchrl.objectives import SACLoss, SoftUpdate, ValueEstimators

from blend_rl.neural.loop import LeanSampler, make_replay_buffer, update
from blend_rl.neural.losses import ADAM_KWARGS, SAC_DEACTIVATE_VMAP, make_algorithm
from blend_rl.neural.networks import action_box

SIG = {
    "observation_key": "observation",
    "observation_dim": 11,
    "action_kind": "continuous",
    "action_dim": 3,
    "action_low": [-1.0, -2.0, -0.5],
    "action_high": [1.0, 2.0, 0.5],
    "observation_low": None,
    "observation_high": None,
}
ALGO = OmegaConf.create(
    {
        "name": "sac",
        "hidden": [32, 32],
        "activation": "relu",
        "critic_layer_norm": False,
        "num_qvalue_nets": 2,
        "loss_function": "l2",
        "alpha": 0.2,
        "learn_alpha": False,
        "min_alpha": None,
        "target_entropy": None,
        "gamma": 0.97,
        "tau": 0.05,
        "actor_lr": 1e-3,
        "critic_lr": 1e-3,
        "alpha_lr": 1e-3,
        "batch_size": 32,
        "buffer_size": 1000,
        "frames": 1000,
        "prioritized": False,
        "demos": None,
        "demo_ratio": 0.0,
        "grad_clip": None,
    }
)


def _transitions(n=200):
    g = torch.Generator().manual_seed(1)
    low, high = torch.tensor(SIG["action_low"]), torch.tensor(SIG["action_high"])
    return TensorDict(
        {
            "observation": torch.randn(n, 11, generator=g),
            "action": low + (high - low) * torch.rand(n, 3, generator=g),
            "step_count": torch.arange(n).reshape(n, 1),  # a stored key the loss does not read
            "next": TensorDict(
                {
                    "observation": torch.randn(n, 11, generator=g),
                    "reward": torch.randn(n, 1, generator=g),
                    "done": torch.zeros(n, 1, dtype=torch.bool),
                    "terminated": torch.rand(n, 1, generator=g) < 0.2,
                },
                [n],
            ),
        },
        [n],
    )


def test_lean_sampler_draws_the_batches_of_rb_sample():
    rb = make_replay_buffer(ALGO)
    rb.extend(_transitions())
    lean = LeanSampler(rb)
    assert LeanSampler.applies(rb)
    for seed in range(3):
        torch.manual_seed(seed)
        ref = rb.sample()
        torch.manual_seed(seed)
        got = lean()
        assert set(got.keys(True, True)) == {
            "observation",
            "action",
            ("next", "observation"),
            ("next", "reward"),
            ("next", "terminated"),
            ("next", "done"),
        }
        for key in got.keys(True, True):
            torch.testing.assert_close(got.get(key), ref.get(key), rtol=0, atol=0)
    # a buffer with a transform (shaping on sample) keeps rb.sample()
    from torchrl.envs import Compose, RewardScaling

    shaped = TensorDictReplayBuffer(
        storage=LazyTensorStorage(10), sampler=RandomSampler(), batch_size=4, transform=Compose(RewardScaling(0.0, 2.0))
    )
    assert not LeanSampler.applies(shaped)


@pytest.mark.parametrize("learn_alpha", [False, True])
def test_lean_updates_give_the_parameters_of_torchrls_reference_path(learn_alpha):
    cfg = OmegaConf.merge(ALGO, {"learn_alpha": learn_alpha})
    torch.manual_seed(0)
    algo = make_algorithm(cfg, SIG)
    start = {k: v.clone() for k, v in algo.loss.state_dict().items()}
    ref = SACLoss(
        copy.deepcopy(algo.loss.actor_network),
        copy.deepcopy(algo.loss.qvalue_network),
        num_qvalue_nets=2,
        loss_function="l2",
        alpha_init=0.2,
        fixed_alpha=not learn_alpha,
        action_spec=action_box(SIG),
        deactivate_vmap=SAC_DEACTIVATE_VMAP,
    )
    ref.make_value_estimator(ValueEstimators.TD0, gamma=0.97)
    ref.load_state_dict(algo.loss.state_dict())
    ref_opts = [
        torch.optim.Adam(list(ref.actor_network_params.values(True, True)), lr=1e-3, **ADAM_KWARGS),
        torch.optim.Adam(list(ref.qvalue_network_params.values(True, True)), lr=1e-3, **ADAM_KWARGS),
    ]
    if learn_alpha:
        ref_opts.append(torch.optim.Adam([ref.log_alpha], lr=1e-3, **ADAM_KWARGS))
    ref_target = SoftUpdate(ref, tau=0.05)
    rb_ref, rb_lean = make_replay_buffer(cfg), make_replay_buffer(cfg)
    rb_ref.extend(_transitions())
    rb_lean.extend(_transitions())
    lean = LeanSampler(rb_lean)
    for step in range(5):
        torch.manual_seed(100 + step)
        batch = rb_ref.sample()
        out = ref(batch)
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
        for opt in ref_opts:
            opt.zero_grad()
        total.backward()
        for opt in ref_opts:
            opt.step()
        ref_target.step()
        torch.manual_seed(100 + step)
        update(algo, lean(), grad_clip=None, frames=step)
    moved = 0
    for (key, want), (key2, got) in zip(ref.state_dict().items(), algo.loss.state_dict().items(), strict=True):
        assert key == key2
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6, msg=key)
        moved += int("target" in key and not torch.equal(got, start[key]))
    assert moved > 0  # the targets did move (the soft update ran)


def _algo_and_buffer(cfg):
    torch.manual_seed(0)
    algo = make_algorithm(cfg, SIG)
    rb = make_replay_buffer(cfg)
    rb.extend(_transitions())
    return algo, LeanSampler(rb)


def _run_updates(step, sampler, n=3):
    for i in range(n):
        torch.manual_seed(200 + i)
        step(sampler(), i)


def test_graph_update_is_update_without_the_host_check():
    """algo.cudagraphs captures graph_update: on the CPU (no capture) it gives update()'s parameters."""
    from blend_rl.neural.loop import graph_update

    ref, ref_rb = _algo_and_buffer(ALGO)
    _run_updates(lambda b, f: update(ref, b, grad_clip=None, frames=f), ref_rb)
    algo, rb = _algo_and_buffer(ALGO)
    fn = graph_update(algo, grad_clip=None)
    _run_updates(lambda b, f: fn(b), rb)
    for (key, want), got in zip(ref.loss.state_dict().items(), algo.loss.state_dict().values(), strict=True):
        torch.testing.assert_close(got, want, rtol=0, atol=0, msg=key)


def test_cudagraphs_without_cuda_is_refused_before_any_work(tmp_path):
    from conftest import compose_config

    from blend_rl.run import BlendError, run
    from blend_rl.schema import register_configs

    register_configs()
    cfg = compose_config(["experiment=sac_gym", "env=pusher", "device=cpu", "algo.cudagraphs=true"])
    with pytest.raises(BlendError, match=r"algo.cudagraphs=true .* needs device=cuda"):
        run(cfg, run_dir=tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.slow  # compiles the loss with inductor (C++ codegen): minutes on a shared CPU
def test_compiled_loss_gives_the_eager_parameters(monkeypatch):
    """algo.compile=true: torch.compile of the loss (forward and backward), the same updates as eager (with
    inductor's random numbers from torch's own generator, so that both draw the same actions)."""
    import torch._inductor.config as inductor

    from blend_rl.neural.loop import make_update_step

    monkeypatch.setattr(inductor, "fallback_random", True)

    cfg = OmegaConf.create({"algo": ALGO, "device": "cpu"})
    ref, ref_rb = _algo_and_buffer(ALGO)
    _run_updates(make_update_step(cfg, ref), ref_rb)
    algo, rb = _algo_and_buffer(ALGO)
    compiled = OmegaConf.merge(cfg, {"algo": {"compile": True}})
    _run_updates(make_update_step(compiled, algo), rb)
    for (key, want), got in zip(ref.loss.state_dict().items(), algo.loss.state_dict().values(), strict=True):
        torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-5, msg=key)


def test_loss_stats_means_are_summed_as_the_outputs_come():
    """LossStats: each key's mean over the outputs that carried it (scalars only), read at pop(); an output's values
    are taken when it is added (a CUDA graph's static outputs are overwritten by the next replay), and a value that
    carries a graph leaves none behind."""
    from blend_rl.neural.updates import LossStats

    stats = LossStats()
    g = torch.Generator().manual_seed(0)
    rows = [torch.randn(3, generator=g) for _ in range(7)]
    for i, (a, b, c) in enumerate(rows):
        out = TensorDict({"loss_a": a.clone(), "loss_b": b.reshape(1).clone(), "vector": torch.ones(4)}, [])
        stats.add(out)
        out.get("loss_a").add_(1e3)  # written after add(): not counted
        if i % 2:
            stats.add(TensorDict({"shaping_c": c.clone()}, []))
    leaf = torch.tensor(2.0, requires_grad=True)
    stats.add(TensorDict({"loss_a": leaf * 3.0}, []))
    means = stats.pop()
    assert set(means) == {"loss_a", "loss_b", "shaping_c"}  # "vector" is no scalar
    want_a = torch.stack([r[0] for r in rows] + [torch.tensor(6.0)]).double().mean()
    assert means["loss_a"] == pytest.approx(float(want_a), rel=1e-12)
    assert means["loss_b"] == pytest.approx(float(torch.stack([r[1] for r in rows]).double().mean()), rel=1e-12)
    assert means["shaping_c"] == pytest.approx(float(torch.stack([r[2] for r in rows[1::2]]).double().mean()))
    assert leaf.grad is None and stats.pop() == {}  # popped: the next interval starts empty
    stats.add(TensorDict({"loss_a": torch.tensor(5.0)}, []))
    assert stats.pop() == {"loss_a": 5.0}
