"""The neural half end to end: envs with reward terms and sub-rewards, the one off-policy loop for SAC and soft-Q,
its outputs (metrics, TensorBoard tags, policy.pt + load_policy), the shaping seam, several collector workers."""

import json
from pathlib import Path

import pytest
import torch
from conftest import TINY_SAC, compose_config
from omegaconf import OmegaConf
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from torchrl.data import Unbounded
from torchrl.envs import Transform

from blend_rl.run import BlendError, run
from blend_rl.schema import register_configs

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
register_configs()
TINY = list(TINY_SAC)
TAXI = ["algo=soft_q", "env=taxi_onehot", "env.time_limit=30"]


def make_cfg(overrides):
    return compose_config(overrides)


def scalar_tags(run_dir):
    acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    acc.Reload()
    return acc


# ---------------------------------------------------------------------------------------------------------- envs


def env_cfg(name, **extra):
    return OmegaConf.merge(make_cfg(["experiment=sac_gym", f"env={name}"]).env, extra)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["halfcheetah", "pusher"])
def test_reward_terms_sum_to_the_reward(name):
    from blend_rl.neural.envs import make_env

    cfg = env_cfg(name)
    td = make_env(cfg, seed=0).rollout(5)
    terms = td["next", "reward_terms"]
    assert sorted(terms.keys()) == sorted(cfg.terms)
    total = sum(terms[t] for t in cfg.terms)
    assert torch.allclose(total, td["next", "reward"], atol=1e-5)
    assert td["observation"].dtype == torch.float32  # DoubleToFloat
    assert td["next", "step_count"].flatten().tolist() == [1, 2, 3, 4, 5]


def test_subreward_override_replaces_the_reward_by_its_weighted_terms():
    from blend_rl.neural.envs import make_env

    cfg = env_cfg("pusher", subreward="reach")
    td = make_env(cfg, seed=0).rollout(5)
    t = td["next", "reward_terms"]
    assert torch.allclose(td["next", "reward"], t["reward_near"] + 0.5 * t["reward_ctrl"], atol=1e-6)


@pytest.mark.slow
def test_bad_splits_and_term_lists_are_refused():
    from blend_rl.neural.envs import make_env

    with pytest.raises(ValueError, match="env.subreward='nope' is not one of env.subrewards"):
        make_env(env_cfg("halfcheetah", subreward="nope"))
    bad = env_cfg("pusher")
    bad.subrewards.reach.reward_ctrl = 0.2
    with pytest.raises(ValueError, match="do not sum to the env reward.*reward_ctrl"):
        make_env(bad)
    cfg = env_cfg("halfcheetah")
    cfg.terms = ["reward_forward"]
    cfg.subrewards = {"forward": {"reward_forward": 1.0}}
    with pytest.raises(ValueError, match=r"reward terms \['reward_forward'\] do not sum to the env reward"):
        make_env(cfg, seed=0).rollout(3)


@pytest.mark.slow
def test_taxi_is_one_hot_with_integer_actions_and_truncates_at_its_limit():
    from blend_rl.neural.envs import env_signature, make_env

    env = make_env(env_cfg("taxi_onehot", time_limit=30), seed=0)
    assert env_signature(env) == {
        "observation_key": "observation",
        "observation_dim": 500,
        "action_kind": "discrete",
        "n_actions": 6,
    }
    td = env.rollout(100)
    assert td.shape == (30,) and (td["observation"].sum(-1) == 1).all()
    assert td["next", "truncated"][-1].item() and not td["next", "terminated"].any()
    terms = td["next", "reward_terms"]
    assert torch.allclose(sum(terms[t] for t in ("move", "dropoff", "illegal", "wall")), td["next", "reward"])


# ---------------------------------------------------------------------------------------------------------- runs


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("sac") / "run"
    metrics = run(make_cfg(TINY), run_dir=run_dir)
    return run_dir, metrics


@pytest.mark.slow
def test_sac_run_folder(sac_run):
    run_dir, metrics = sac_run
    for name in (".hydra/config.yaml", "policy.pt", "metrics.json", "curves.csv"):
        assert (run_dir / name).is_file(), name
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == [
        "ckpt_000000000100.pt",
        "ckpt_000000000200.pt",
        "ckpt_000000000300.pt",
    ]
    saved = json.loads((run_dir / "metrics.json").read_text())
    assert saved["algo"] == "sac" and saved["env"] == "halfcheetah" and saved["status"] == "completed"
    assert saved["frames"] == 300 and saved["x_unit"] == "frames"
    # updates start with the batch that completes the random frames: (300 - 100 + 20) * utd 1
    assert saved["updates"] == 220
    assert [e["frames"] for e in saved["evals"]] == [0, 100, 200, 300]
    assert saved["episodes"] == 6  # 300 frames of 50-step episodes
    assert (run_dir / "curves.csv").read_text().splitlines()[0] == "mode,frame,return"


def test_sac_tensorboard_tags(sac_run):
    run_dir, _ = sac_run
    acc = scalar_tags(run_dir)
    tags = set(acc.Tags()["scalars"])
    for tag in (
        "train/loss_actor",
        "train/loss_qvalue",
        "train/alpha",
        "train/entropy",
        "train/episode_return",
        "train/episode_length",
        "eval/return",
        "eval/return_full",
        "time/frames_per_s",
        "time/updates_per_s",
    ):
        assert tag in tags, tag
    assert any(t.startswith("hparams/") for t in tags)
    assert [e.step for e in acc.Scalars("eval/return")] == [0, 100, 200, 300]
    assert all(e.value > 0 for e in acc.Scalars("time/frames_per_s"))


def test_policy_pt_rebuilds_the_trained_sac_policy(sac_run):
    from blend_rl.neural.checkpoint import load_policy

    run_dir, metrics = sac_run
    policy = load_policy(run_dir, "cpu", algo="sac", alpha=0.2, gamma=0.99)
    assert policy.algo == "sac" and policy.alpha == pytest.approx(0.2) and policy.frames == 300
    obs = torch.randn(5, 17)
    actions = policy.sample(obs, 4)
    assert actions.shape == (4, 5, 6) and actions.abs().max() <= 1.0
    assert policy.q(obs, actions).shape == (4, 5) and policy.log_prob(obs, actions).shape == (4, 5)
    assert policy.value(obs).shape == (5,)
    assert not any(p.requires_grad for p in policy.q_nets.parameters())
    # the stored twin Q-nets are the trained ones: min over them is what the critic used
    assert len(policy.q_nets) == 2
    assert not torch.equal(policy.q_nets[0](obs, actions[0]), policy.q_nets[1](obs, actions[0]))


@pytest.mark.slow
def test_layer_norm_critics_train_save_resume_and_reload(tmp_path):
    """algo.critic_layer_norm: the Q-nets get LayerNorm; policy.pt rebuilds them (the loaded critic is the trained
    one), and a checkpoint refuses to resume without the key."""
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.neural.envs import env_signature, make_env
    from blend_rl.neural.losses import make_algorithm

    cfg = make_cfg(TINY + ["algo.critic_layer_norm=true", "algo.frames=200"])
    metrics = run(cfg, run_dir=tmp_path / "ln")
    assert metrics["status"] == "completed"
    policy = load_policy(tmp_path / "ln")
    assert any(isinstance(m, torch.nn.LayerNorm) for m in policy.q_nets[0].modules())
    ln = [m for m in policy.q_nets[0].modules() if isinstance(m, torch.nn.LayerNorm)][0]
    assert not torch.allclose(ln.weight, torch.ones_like(ln.weight))  # trained, not a fresh LayerNorm
    env = make_env(cfg.env)
    algo = make_algorithm(cfg.algo, env_signature(env))
    env.close()
    assert any(isinstance(m, torch.nn.LayerNorm) for m in algo.loss.qvalue_network.modules())
    with pytest.raises(BlendError, match="critic_layer_norm"):
        run(make_cfg(TINY + ["algo.frames=300", f"resume={tmp_path / 'ln'}"]), run_dir=tmp_path / "x")


def test_load_policy_refuses_missing_and_incompatible_folders(sac_run, tmp_path):
    from blend_rl.neural.checkpoint import PolicyError, load_policy

    run_dir, _ = sac_run
    with pytest.raises(PolicyError, match=f"{tmp_path / 'none'} does not exist.*python train.py experiment=sac_gym"):
        load_policy(tmp_path / "none")
    with pytest.raises(PolicyError, match="holds no policy.pt"):
        load_policy(tmp_path)
    with pytest.raises(PolicyError, match="it is a sac policy, soft_q is needed"):
        load_policy(run_dir, algo="soft_q")
    with pytest.raises(PolicyError, match="alpha=0.2.*alpha=0.5"):
        load_policy(run_dir, alpha=0.5)
    with pytest.raises(PolicyError, match="gamma=0.99, this run uses gamma=0.9"):
        load_policy(run_dir, gamma=0.9)
    (tmp_path / "policy.pt").write_bytes(b"garbage")
    with pytest.raises(PolicyError, match="cannot read"):
        load_policy(tmp_path)


@pytest.mark.slow
def test_soft_q_on_one_hot_taxi(tmp_path):
    from blend_rl.neural.checkpoint import load_policy

    metrics = run(make_cfg(TINY + TAXI + ["algo.utd_ratio=0.5"]), run_dir=tmp_path)
    assert metrics["algo"] == "soft_q" and metrics["updates"] == 110
    tags = set(scalar_tags(tmp_path).Tags()["scalars"])
    assert {"train/loss_qvalue", "train/td_abs", "train/entropy", "eval/return"} <= tags
    policy = load_policy(tmp_path, algo="soft_q", alpha=0.1)
    obs = torch.eye(500)[:7]
    q = policy.q_all(obs)
    assert q.shape == (7, 6)
    assert torch.allclose(policy.value(obs), 0.1 * torch.logsumexp(q / 0.1, -1))
    assert torch.allclose(policy.log_prob(obs, torch.zeros(7, dtype=torch.long)), torch.log_softmax(q / 0.1, -1)[:, 0])
    assert policy.sample(obs, 3).shape == (3, 7)


@pytest.mark.slow
def test_wrong_algorithm_for_the_action_space_and_prioritized_replay_are_refused(tmp_path):
    with pytest.raises(BlendError, match="algo=sac needs a continuous action space"):
        run(make_cfg(TINY + ["env=taxi_onehot"]), run_dir=tmp_path / "a")
    with pytest.raises(BlendError, match="algo.prioritized=true is unavailable"):
        run(make_cfg(TINY + ["algo.prioritized=true"]), run_dir=tmp_path / "b")
    with pytest.raises(BlendError, match="shaping.subpolicies must list the sub-policies' run folders"):
        run(make_cfg(TINY + ["shaping=value"]), run_dir=tmp_path / "c")


# -------------------------------------------------------------------------------------------------- shaping seam


class AddOnePerStep(Transform):
    """Collector-side stand-in for ValueShaping: reward + 1, the unshaped reward kept in ("next", "reward_raw")."""

    def __init__(self):
        super().__init__(in_keys=[], out_keys=[])

    def _step(self, tensordict, next_tensordict):
        reward = next_tensordict.get("reward")
        next_tensordict.set("reward_raw", reward.clone())
        next_tensordict.set("reward", reward + 1.0)
        return next_tensordict

    def _reset(self, tensordict, tensordict_reset):
        return tensordict_reset.set("reward_raw", torch.zeros(1))

    def transform_observation_spec(self, observation_spec):
        observation_spec["reward_raw"] = Unbounded((1,), dtype=torch.float32)
        return observation_spec


class DoubleOnSample(Transform):
    """Replay-buffer-side stand-in: doubles the sampled reward."""

    def __init__(self):
        super().__init__(in_keys=[], out_keys=[])

    def forward(self, tensordict):
        tensordict.set(("next", "reward"), 2.0 * tensordict.get(("next", "reward")))
        return tensordict


@pytest.mark.slow
def test_shaping_seam_applies_both_transforms_and_logs_raw_and_shaped(tmp_path, monkeypatch):
    import blend_rl.neural.envs as envs

    assert envs.make_shaping(make_cfg(TINY)) == (None, None)
    seen = {}

    def fake_shaping(cfg, **kwargs):
        seen.update(kwargs)
        return [AddOnePerStep()], DoubleOnSample()

    monkeypatch.setattr(envs, "make_shaping", fake_shaping)
    metrics = run(make_cfg(TINY), run_dir=tmp_path)
    assert seen["env_signature"]["observation_dim"] == 17
    acc = scalar_tags(tmp_path)
    raw = [e.value for e in acc.Scalars("train/episode_return")]
    shaped = [e.value for e in acc.Scalars("train/episode_return_shaped")]
    assert shaped == pytest.approx([r + 50 for r in raw], abs=1e-3)  # +1 on each of 50 steps
    raw_mean = [e.value for e in acc.Scalars("shaping/reward_raw_mean")]
    shaped_mean = [e.value for e in acc.Scalars("shaping/reward_mean")]
    assert shaped_mean == pytest.approx([2 * (r + 1) for r in raw_mean], abs=1e-4)
    # evaluation measures the unshaped objective on its own env
    assert all(abs(e["return"] - e["return_full"]) < 1e-3 for e in metrics["evals"])


# --------------------------------------------------------------------------------------------- several workers


@pytest.mark.slow
def test_multi_sync_collector(tmp_path):
    metrics = run(
        make_cfg(TINY + ["collector=multi_sync", "collector.frames_per_batch=20", "algo.frames=200"]), run_dir=tmp_path
    )
    assert metrics["status"] == "completed" and metrics["frames"] == 200
    assert metrics["episodes"] == 4 and metrics["updates"] == 120


@pytest.mark.slow
def test_distributed_collector_nodes(tmp_path):
    """collector=distributed: two TorchRL DistributedSyncCollector nodes (local processes, gloo) feed the learner;
    the frame budget is met, also when a finished run is resumed with a larger one."""
    over = TINY + ["collector=distributed", "collector.frames_per_batch=20", "algo.frames=200"]
    metrics = run(make_cfg(over), run_dir=tmp_path)
    assert metrics["status"] == "completed" and metrics["frames"] == 200
    assert metrics["updates"] == 120  # utd 1 after the random frames: the same schedule as the local collectors
    # resumed with a larger budget, the nodes are asked for exactly what is left
    metrics = run(make_cfg(over[:-1] + ["algo.frames=260", f"resume={tmp_path}"]), run_dir=tmp_path / "next")
    assert metrics["resumed_from"] == 200 and metrics["frames"] == 260 and metrics["status"] == "completed"
    with pytest.raises(BlendError, match="collector.backend"):
        run(make_cfg(TINY + ["collector.backend=ray"]), run_dir=tmp_path / "bad")
    with pytest.raises(BlendError, match="collector.launcher"):
        run(make_cfg(over + ["collector.launcher=slurm"]), run_dir=tmp_path / "bad2")


@pytest.mark.slow
def test_pusher_trains_on_one_sub_reward_with_one_override(tmp_path):
    metrics = run(make_cfg(TINY + ["env=pusher", "env.subreward=reach", "algo.frames=200"]), run_dir=tmp_path)
    assert metrics["env"] == "pusher" and metrics["subreward"] == "reach" and metrics["status"] == "completed"
    # eval/return is the sub-reward's return; eval/return_full the env's own reward
    assert all(e["return"] != e["return_full"] for e in metrics["evals"])
    from blend_rl.neural.checkpoint import load_policy

    policy = load_policy(tmp_path)
    assert policy.subreward == "reach" and policy.signature["action_dim"] == 7
    assert policy.sample(torch.zeros(2, 23)).abs().max() <= 2.0  # Pusher's action box is [-2, 2]
