"""Blending with neural sub-policies end to end: sub-policies on Pusher's sub-rewards, then the composite learned
through ValueShaping in the env and on replay samples."""

import json
from pathlib import Path

import pytest
import torch
from conftest import TINY_PUSHER, TINY_TAXI_BUDGET, compose_config
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from blend_rl.run import BlendError, run
from blend_rl.schema import register_configs

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
register_configs()
TINY = list(TINY_PUSHER)


def make_cfg(overrides):
    return compose_config(overrides)


@pytest.fixture(scope="module")
def subpolicies(tmp_path_factory):
    root = tmp_path_factory.mktemp("subs")
    for name in ("reach", "push", "zero"):
        run(make_cfg(TINY + [f"env.subreward={name}"]), run_dir=root / name)
    return root


@pytest.mark.parametrize(
    "mode,where", [("value", "env"), ("value_corrected", "replay"), ("log_policy", "env"), ("advantage", "replay")]
)
@pytest.mark.slow
def test_composite_learns_through_value_shaping(subpolicies, tmp_path, mode, where):
    subs = f"[{subpolicies / 'reach'},{subpolicies / 'push'}]"
    extra = [f"shaping.zero_reward={subpolicies / 'zero'}"] if mode == "value_corrected" else []
    metrics = run(
        make_cfg(
            TINY
            + [f"shaping={mode}", f"shaping.subpolicies={subs}", f"shaping.where={where}", "shaping.n_samples=4"]
            + extra
        ),
        run_dir=tmp_path,
    )
    assert metrics["status"] == "completed"
    acc = EventAccumulator(str(tmp_path), size_guidance={"scalars": 0})
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert "shaping/reward_raw_mean" in tags and "shaping/reward_mean" in tags
    assert list(metrics["modes"]) == [mode]

    # the composite's policy and checkpoints never contain the frozen sub-policies' weights: same size as the
    # policy of a sub-policy run (same architecture, no shaping)
    def numel(path):
        data = torch.load(path, weights_only=True)
        stack = [data]
        total = 0
        while stack:
            item = stack.pop()
            if isinstance(item, torch.Tensor):
                total += item.numel()
            elif isinstance(item, dict):
                stack.extend(item.values())
            elif isinstance(item, (list, tuple)):
                stack.extend(item)
        return total

    assert numel(tmp_path / "policy.pt") == numel(subpolicies / "reach" / "policy.pt")
    ckpts = sorted((tmp_path / "checkpoints").glob("ckpt_*.pt"))
    sub_ckpt = sorted((subpolicies / "reach" / "checkpoints").glob("ckpt_*.pt"))[-1]
    assert ckpts and numel(ckpts[-1]) == numel(sub_ckpt)
    assert json.loads((tmp_path / "metrics.json").read_text())["status"] == "completed"


@pytest.mark.slow
def test_loading_subpolicies_leaves_the_random_stream_alone(subpolicies, tmp_path):
    """The modes of a seed share their random numbers: a shaped learner draws the same exploration (here the
    random-action phase) as the unshaped one, so a paired comparison measures the shaping, not another draw."""
    from blend_rl.neural.checkpoint import load_policy

    torch.manual_seed(7)
    expected = torch.rand(4)
    torch.manual_seed(7)
    load_policy(subpolicies / "reach")
    assert torch.equal(torch.rand(4), expected)

    def first_returns(folder):  # the two episodes of the random phase (init_random_frames=80, 40 steps each)
        acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
        acc.Reload()
        return [e.value for e in acc.Scalars("train/episode_return")][:2]

    subs = f"[{subpolicies / 'reach'},{subpolicies / 'push'}]"
    common = TINY + ["algo.frames=100", "algo.eval_every=100"]  # random phase: the first 80 frames
    run(make_cfg(common), run_dir=tmp_path / "none")
    run(make_cfg(common + ["shaping=value", f"shaping.subpolicies={subs}"]), run_dir=tmp_path / "value")
    none, value = first_returns(tmp_path / "none"), first_returns(tmp_path / "value")
    assert len(none) == 2 and value == none


@pytest.mark.parametrize("mode", ["value", "value_corrected"])
def test_fused_potential_equals_the_per_network_sum(subpolicies, mode):
    """The batched Phi (what make_value_shaping uses for SAC sub-policies) is the same function as the sum of the
    sub-policies' own soft values, here on Pusher's [-2, 2] action box (the TanhNormal's affine part)."""
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.shaping.factory import fused_potential, soft_value_of
    from blend_rl.shaping.transform import ValueShaping

    pols = [load_policy(subpolicies / n) for n in ("reach", "push")]
    zero = load_policy(subpolicies / "zero") if mode == "value_corrected" else None
    values = [soft_value_of(p, 4) for p in pols]
    coefs = [1.0, 1.0] + ([-1.0] if zero is not None else [])
    fused = fused_potential(pols + ([zero] if zero is not None else []), coefs, 4)
    assert fused is not None
    zero_value = soft_value_of(zero, 4) if zero is not None else None
    plain = ValueShaping(values, gamma=0.99, mode=mode, zero_value=zero_value)
    fast = ValueShaping(values, gamma=0.99, mode=mode, zero_value=zero_value, potential_fn=fused)
    torch.manual_seed(0)
    for shape in [
        (pols[0].signature["observation_dim"],),
        (7, pols[0].signature["observation_dim"]),
        (3, 2, pols[0].signature["observation_dim"]),
    ]:
        obs = 3 * torch.randn(*shape)  # large inputs reach tanh saturation too
        a, b = plain.potential(obs), fast.potential(obs)
        assert a.shape == b.shape == shape[:-1]
        torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-5)
    assert fused_potential([], [], 4) is None  # nothing to fuse: the per-network path is used


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["q_sum", "max_q"])
def test_zero_shot_baselines_are_evaluated_without_training(subpolicies, tmp_path, mode):
    subs = f"[{subpolicies / 'reach'},{subpolicies / 'push'}]"
    metrics = run(
        make_cfg(TINY + [f"shaping={mode}", f"shaping.subpolicies={subs}", "shaping.n_samples=4"]), run_dir=tmp_path
    )
    assert metrics["updates"] == 0 and metrics["zero_shot"]["subpolicies"][0].endswith("reach")
    entry = metrics["modes"][mode]
    assert entry["final_return"] == entry["auc"] and entry["final_return"] < 0  # Pusher rewards are costs
    assert (tmp_path / "curves.csv").read_text().splitlines()[0] == "mode,frame,return"


def test_entropy_corrected_zero_shot_q_sum_end_to_end(subpolicies, tmp_path):
    """shaping=q_sum shaping.entropy_correction=true on SAC sub-policies: the run loads the zero-reward policy, and
    every candidate is scored by Q_reach + Q_push - Q_zero (checked against the three critics directly)."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.shaping.factory import make_composed_policy

    subs = f"[{subpolicies / 'reach'},{subpolicies / 'push'}]"
    over = TINY + [
        "shaping=q_sum",
        f"shaping.subpolicies={subs}",
        "shaping.n_samples=4",
        "shaping.entropy_correction=true",
        f"shaping.zero_reward={subpolicies / 'zero'}",
    ]
    metrics = run(make_cfg(over), run_dir=tmp_path)
    assert metrics["updates"] == 0 and metrics["modes"]["q_sum"]["final_return"] < 0
    cfg = make_cfg(over)
    reach = load_policy(subpolicies / "reach")
    policy = make_composed_policy(cfg, "q_sum", env_signature=reach.signature, load_policy=load_policy)
    assert policy.zero is not None
    torch.manual_seed(3)
    obs = torch.randn(64, reach.signature["observation_dim"])
    torch.manual_seed(4)
    act = policy.act(obs)
    # the same candidates (same seed), scored by hand
    torch.manual_seed(4)
    plain = make_composed_policy(make_cfg(over[:-2]), "q_sum", env_signature=reach.signature, load_policy=load_policy)
    pols, zero = plain.policies, policy.zero
    cands = []
    for p in pols:
        cands.append(p.sample(obs, plain.k))
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            cands.append(p.sample(obs, 1))
    cands = torch.cat(cands)
    obs_c = obs.unsqueeze(0).expand(cands.shape[0], *obs.shape)
    score = pols[0].q(obs_c, cands) + pols[1].q(obs_c, cands) - zero.q(obs_c, cands)
    best = score.argmax(0)
    torch.testing.assert_close(act, cands[best, torch.arange(64)])
    uncorrected = (score + zero.q(obs_c, cands)).argmax(0)
    assert (uncorrected != best).any()  # Q_zero depends on the action: the correction changes some choices


def test_composed_policy_rules():
    """Discrete q_sum / max_q pick the argmax of the summed / maximal Q-values."""
    from blend_rl.shaping.baselines import ComposedPolicy

    class Fake:
        discrete = True

        def __init__(self, q):
            self._q = torch.tensor(q)

        def q_all(self, obs):
            return self._q.expand(obs.shape[0], -1)

    a, b = Fake([1.0, 0.0, 0.9]), Fake([0.0, 1.0, 0.9])
    obs = torch.zeros(2, 3)
    assert ComposedPolicy([a, b], "q_sum").act(obs).tolist() == [2, 2]  # 1.8 beats 1.0
    assert ComposedPolicy([a, b], "max_q").act(obs).tolist() == [0, 0]  # max 1.0, first index


def test_entropy_corrected_q_sum_subtracts_the_zero_reward_q():
    """shaping=q_sum entropy_correction: argmax_a [sum_i Q_i - (n - 1) Q_0]; n = 1 leaves the sum alone."""
    from omegaconf import OmegaConf

    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.shaping.baselines import ComposedPolicy
    from blend_rl.shaping.factory import check_neural_options, make_composed_policy

    class Fake:
        discrete = True

        def __init__(self, q):
            self._q = torch.tensor(q)

        def q_all(self, obs):
            return self._q.expand(obs.shape[0], -1)

    a, b = Fake([1.0, 0.0, 0.9]), Fake([0.0, 1.0, 0.9])
    zero = Fake([0.0, 0.0, 0.9])  # the entropy bonus that both Q_i count on action 2
    obs = torch.zeros(2, 3)
    assert ComposedPolicy([a, b], "q_sum").act(obs).tolist() == [2, 2]  # 1.8 (two bonuses) beats 1.0
    assert ComposedPolicy([a, b], "q_sum", zero_policy=zero).act(obs).tolist() == [0, 0]  # 1.0 > 0.9
    assert ComposedPolicy([a], "q_sum", zero_policy=zero).act(obs).tolist() == [0, 0]  # n = 1: no correction
    with pytest.raises(ValueError, match="applies to q_sum, not max_q"):
        ComposedPolicy([a, b], "max_q", zero_policy=zero)
    # the option is accepted for q_sum only, and needs the zero-reward run
    check_neural_options(OmegaConf.create({"modes": ["q_sum"], "entropy_correction": True}))
    check_neural_options(OmegaConf.create({"modes": ["q_init"], "entropy_correction": True}))
    with pytest.raises(ValueError, match="entropy_correction=True is implemented for"):
        check_neural_options(OmegaConf.create({"modes": ["value"], "entropy_correction": True}))
    cfg = OmegaConf.create(
        {
            "shaping": {
                "modes": ["q_sum"],
                "entropy_correction": True,
                "zero_reward": None,
                "subpolicies": ["/nonexistent/a", "/nonexistent/b"],
            },
            "algo": {"gamma": 0.99, "alpha": 0.2, "learn_alpha": False},
        }
    )
    with pytest.raises(ValueError, match="needs shaping.zero_reward"):
        make_composed_policy(cfg, "q_sum", env_signature=None, load_policy=load_policy)


@pytest.mark.slow
def test_bad_subpolicy_folders_are_refused(subpolicies, tmp_path):
    with pytest.raises(BlendError, match="does not exist"):
        run(make_cfg(TINY + ["shaping=value", f"shaping.subpolicies=[{tmp_path / 'nope'}]"]), run_dir=tmp_path / "a")
    with pytest.raises(BlendError, match="zero_reward"):
        run(
            make_cfg(TINY + ["shaping=value_corrected", f"shaping.subpolicies=[{subpolicies / 'reach'}]"]),
            run_dir=tmp_path / "b",
        )
    with pytest.raises(BlendError, match="one learner"):
        run(make_cfg(TINY + ["shaping=all"]), run_dir=tmp_path / "c")


@pytest.mark.slow
def test_taxi_blend_neural_runs_every_mode_and_resumes(tmp_path):
    tiny = ["experiment=taxi_blend_neural", *TINY_TAXI_BUDGET]
    metrics = run(make_cfg(tiny), run_dir=tmp_path)
    assert list(metrics["modes"]) == ["none", "value", "value_corrected", "log_policy", "q_init", "q_sum", "max_q"]
    assert sorted(p.name for p in (tmp_path / "subpolicies").iterdir()) == ["task", "walls", "zero"]
    header, *rows = (tmp_path / "curves.csv").read_text().splitlines()
    assert header == "mode,frame,return" and {r.split(",")[0] for r in rows} == set(metrics["modes"])
    # the report sees one run with every mode (the nested runs are summarised by their parent)
    from blend_rl.report import collect_runs, write_report

    assert len(collect_runs(tmp_path)) == 1
    assert "value_corrected" in write_report(tmp_path).read_text()
    # resuming the finished experiment reuses every nested run instead of training again
    stamp = (tmp_path / "modes" / "value" / "metrics.json").stat().st_mtime_ns
    again = run(make_cfg(tiny + [f"resume={tmp_path}"]), run_dir=tmp_path / "ignored")
    assert again["modes"] == metrics["modes"]
    assert (tmp_path / "modes" / "value" / "metrics.json").stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_blend_seeds_can_share_subpolicies_and_skip_them_for_none(tmp_path):
    tiny = [
        "experiment=taxi_blend_neural",
        "algo.hidden=[16]",
        "algo.batch_size=16",
        "algo.frames=80",
        "algo.subpolicy_frames=60",
        "algo.init_random_frames=40",
        "algo.eval_every=40",
        "algo.eval_episodes=1",
        "algo.log_every=40",
        "env.time_limit=30",
        "checkpoint.every=40",
        "collector.frames_per_batch=20",
        "progress=false",
    ]
    first = run(make_cfg(tiny + ["shaping.modes=[value_corrected]"]), run_dir=tmp_path / "s0")
    sub = json.loads((tmp_path / "s0" / "subpolicies" / "task" / "metrics.json").read_text())
    assert sub["frames"] == 60 and first["subpolicies"]["steps"] == 60
    assert first["subpolicies"]["source"] == "trained"
    # a run of the unshaped learner alone needs no sub-policies and trains none
    alone = run(make_cfg(tiny + ["seed=1", "shaping.modes=[none]"]), run_dir=tmp_path / "s1")
    assert not (tmp_path / "s1" / "subpolicies").exists() and list(alone["modes"]) == ["none"]
    # another seed reuses the first run's sub-policies (a resume may not add modes: only the budget may change)
    stamp = (tmp_path / "s1" / "modes" / "none" / "metrics.json").stat().st_mtime_ns
    with pytest.raises(BlendError, match=r"that run does not fit this one \(shaping.modes: \['none'\] there"):
        run(
            make_cfg(
                tiny
                + [
                    "seed=1",
                    "shaping.modes=[none,value,value_corrected]",
                    f"shaping.subpolicies_from={tmp_path / 's0'}",
                    f"resume={tmp_path / 's1'}",
                ]
            ),
            run_dir=tmp_path / "ignored",
        )
    shared = run(
        make_cfg(
            tiny + ["seed=1", "shaping.modes=[value,value_corrected]", f"shaping.subpolicies_from={tmp_path / 's0'}"]
        ),
        run_dir=tmp_path / "s1_shaped",
    )
    assert list(shared["modes"]) == ["value", "value_corrected"]
    assert not (tmp_path / "s1_shaped" / "subpolicies").exists()
    assert shared["subpolicies"]["source"].startswith("reused from") and shared["subpolicies"]["steps"] == 60
    assert shared["subpolicies"]["runs"]["zero"] == str(tmp_path / "s0" / "subpolicies" / "zero")
    assert (tmp_path / "s1" / "modes" / "none" / "metrics.json").stat().st_mtime_ns == stamp  # refused: untouched
    assert (
        json.loads((tmp_path / "s1_shaped" / "modes" / "value" / "metrics.json").read_text())["status"] == "completed"
    )
    # the report counts the shared sub-policies once and does not take the shared folder for a config difference
    from blend_rl.report import write_report

    md = write_report(tmp_path).read_text()
    assert "**180 frames** in all" in md and "serves up to 2 run folders" in md
    assert "differ in config" not in md
    # a folder without finished sub-policies is named, with the command that produces it
    with pytest.raises(BlendError, match=r"holds no finished sub-policy run .*python train.py experiment="):
        run(
            make_cfg(tiny + ["seed=2", "shaping.modes=[value]", f"shaping.subpolicies_from={tmp_path / 's1'}"]),
            run_dir=tmp_path / "s2",
        )


def _copy_subs(subpolicies, dest):
    import shutil

    for name in ("reach", "push"):
        shutil.copytree(subpolicies / name, dest / name)
    return [dest / "reach", dest / "push"]


def test_warm_start_critic_starts_at_the_summed_subcritics(subpolicies):
    """shaping=q_init: every Q-net of the composite starts at sum_i Q_i exactly, and the actor's gradient flows
    through the prior (without it a zero-output critic would give the actor no action gradient at all)."""
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.neural.losses import make_algorithm
    from blend_rl.shaping.baselines import SumQPrior

    cfg = make_cfg(TINY)
    pols = [load_policy(subpolicies / n) for n in ("reach", "push")]
    sig = pols[0].signature
    algo = make_algorithm(cfg.algo, sig, q_prior=SumQPrior(pols))
    assert algo.q_prior is not None
    torch.manual_seed(1)
    obs, act = torch.randn(5, sig["observation_dim"]), torch.rand(5, sig["action_dim"]) * 4 - 2
    expected = pols[0].q(obs, act) + pols[1].q(obs, act)
    for params in (algo.loss.qvalue_network_params, algo.loss.target_qvalue_network_params):
        q = algo.loss._q_all(params, obs, act)
        assert q.shape == (2, 5)
        torch.testing.assert_close(q, expected.expand(2, 5))
    act = act.requires_grad_(True)
    algo.loss._q_all(algo.loss._cached_detached_qvalue_params, obs, act).min(0)[0].sum().backward()
    ref = act.detach().clone().requires_grad_(True)
    (pols[0].q_differentiable(obs, ref) + pols[1].q_differentiable(obs, ref)).sum().backward()
    assert act.grad.abs().sum() > 0
    torch.testing.assert_close(act.grad, ref.grad)
    # without the prior the same config gives a plain critic (random output layer)
    plain = make_algorithm(cfg.algo, sig)
    assert plain.q_prior is None and not torch.allclose(
        plain.loss._q_all(plain.loss.qvalue_network_params, obs, act.detach()), expected.expand(2, 5)
    )


@pytest.mark.slow
def test_entropy_corrected_warm_start(subpolicies, tmp_path):
    """shaping=q_init entropy_correction: the critic starts at Q_reach + Q_push - Q_zero; with one sub-policy the
    correction vanishes; the run's policy.pt carries the coefficients and loads with the corrected prior."""
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.neural.losses import make_algorithm
    from blend_rl.shaping.baselines import SumQPrior

    cfg = make_cfg(TINY)
    pols = [load_policy(subpolicies / n) for n in ("reach", "push")]
    zero = load_policy(subpolicies / "zero")
    sig = pols[0].signature
    algo = make_algorithm(cfg.algo, sig, q_prior=SumQPrior(pols, zero_policy=zero))
    torch.manual_seed(1)
    obs, act = torch.randn(5, sig["observation_dim"]), torch.rand(5, sig["action_dim"]) * 4 - 2
    expected = pols[0].q(obs, act) + pols[1].q(obs, act) - zero.q(obs, act)
    q = algo.loss._q_all(algo.loss.qvalue_network_params, obs, act)
    torch.testing.assert_close(q, expected.expand(2, 5))
    one = SumQPrior(pols[:1], zero_policy=zero)
    assert one.coefs == [1.0] and len(one.policies) == 1  # n = 1: nothing to correct
    subs = f"[{subpolicies / 'reach'},{subpolicies / 'push'}]"
    run(
        make_cfg(
            TINY
            + [
                "shaping=q_init",
                f"shaping.subpolicies={subs}",
                "shaping.entropy_correction=true",
                f"shaping.zero_reward={subpolicies / 'zero'}",
            ]
        ),
        run_dir=tmp_path / "ec",
    )
    loaded = load_policy(tmp_path / "ec")
    assert loaded.prior_coefs == (1.0, 1.0, -1.0) and len(loaded.prior) == 3
    own = torch.stack([net(obs, act) for net in loaded.q_nets]).min(0).values.squeeze(-1)
    torch.testing.assert_close(loaded.q(obs, act), own + expected)
    with pytest.raises(BlendError, match="needs shaping.zero_reward"):
        run(
            make_cfg(TINY + ["shaping=q_init", f"shaping.subpolicies={subs}", "shaping.entropy_correction=true"]),
            run_dir=tmp_path / "bad",
        )


@pytest.mark.slow
def test_warm_started_run_learns_and_its_policy_file_stands_alone(subpolicies, tmp_path):
    """A q_init run trains the residual only (the sub-critics stay as they were), and its policy.pt carries the
    prior: it loads, with Q = prior + residual, after the sub-policy folders are gone."""
    import shutil

    from blend_rl.neural.checkpoint import load_policy

    subs = _copy_subs(subpolicies, tmp_path / "subs")
    before = [load_policy(s) for s in subs]
    metrics = run(
        make_cfg(TINY + ["shaping=q_init", f"shaping.subpolicies=[{subs[0]},{subs[1]}]"]), run_dir=tmp_path / "run"
    )
    assert metrics["status"] == "completed" and list(metrics["modes"]) == ["q_init"]
    # the checkpoints hold the composite's own state only (the prior is rebuilt from shaping.subpolicies on resume)
    ckpt = sorted((tmp_path / "run" / "checkpoints").glob("ckpt_*.pt"))[-1]
    sub_ckpt = sorted((subs[0] / "checkpoints").glob("ckpt_*.pt"))[-1]
    assert set(torch.load(ckpt, weights_only=True)["state"]) == set(torch.load(sub_ckpt, weights_only=True)["state"])
    assert (
        torch.load(ckpt, weights_only=True)["state"]["loss"].keys()
        == torch.load(sub_ckpt, weights_only=True)["state"]["loss"].keys()
    )
    shutil.rmtree(tmp_path / "subs")
    loaded = load_policy(tmp_path / "run")
    assert len(loaded.prior) == 2
    torch.manual_seed(2)
    obs = torch.randn(6, loaded.signature["observation_dim"])
    act = torch.rand(6, loaded.signature["action_dim"]) * 4 - 2
    for p, b in zip(loaded.prior, before):  # the embedded sub-critics are the sub-policies' own, untouched
        torch.testing.assert_close(p.q(obs, act), b.q(obs, act))
    residual = torch.stack([net(obs, act) for net in loaded.q_nets]).min(0).values.squeeze(-1)
    torch.testing.assert_close(loaded.q(obs, act), residual + before[0].q(obs, act) + before[1].q(obs, act))
    assert residual.abs().max() > 0  # the residual learned something (it starts at exactly 0)
    # a warm-started policy used as a sub-policy itself: its soft value includes the prior (no fused shortcut)
    from blend_rl.shaping.factory import fused_potential

    assert fused_potential([loaded, before[0]], [1.0, 1.0], 4) is None


@pytest.mark.slow
def test_warm_start_with_discrete_subpolicies_acts_on_the_summed_q(tmp_path):
    """Soft-Q (Taxi): the composite's Boltzmann policy and loss include the prior; at init its greedy action is
    argmax_a sum_i Q_i."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.neural.losses import make_algorithm
    from blend_rl.shaping.baselines import SumQPrior

    tiny = [
        "experiment=sac_gym",
        "env=taxi_onehot",
        "algo=soft_q",
        "algo.hidden=[16]",
        "algo.batch_size=16",
        "algo.frames=80",
        "algo.init_random_frames=40",
        "algo.eval_every=40",
        "algo.eval_episodes=1",
        "algo.log_every=40",
        "env.time_limit=30",
        "checkpoint.every=40",
        "collector.frames_per_batch=20",
        "progress=false",
    ]
    for name in ("walls", "task"):
        run(make_cfg(tiny + [f"env.subreward={name}"]), run_dir=tmp_path / name)
    pols = [load_policy(tmp_path / n) for n in ("walls", "task")]
    sig = pols[0].signature
    algo = make_algorithm(make_cfg(tiny).algo, sig, q_prior=SumQPrior(pols))
    obs = torch.eye(sig["observation_dim"])[:40]
    summed = pols[0].q_all(obs) + pols[1].q_all(obs)
    torch.testing.assert_close(
        algo.loss._q(TensorDict({sig["observation_key"]: obs}, [40]), algo.loss.qvalue_network_params), summed
    )
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        acted = algo.policy(TensorDict({sig["observation_key"]: obs}, [40])).get("action")
    assert acted.tolist() == summed.argmax(-1).tolist()
    subs = f"[{tmp_path / 'walls'},{tmp_path / 'task'}]"
    metrics = run(make_cfg(tiny + ["shaping=q_init", f"shaping.subpolicies={subs}"]), run_dir=tmp_path / "comp")
    assert metrics["status"] == "completed"
    assert len(load_policy(tmp_path / "comp").prior) == 2


def test_warm_start_refuses_subpolicies_that_do_not_fit(subpolicies, tmp_path):
    """Q_i is a discounted sum: a sub-policy trained at another gamma is on another scale, and is refused."""
    with pytest.raises(BlendError, match="gamma"):
        run(
            make_cfg(TINY + ["shaping=q_init", f"shaping.subpolicies=[{subpolicies / 'reach'}]", "algo.gamma=0.9"]),
            run_dir=tmp_path / "a",
        )
    with pytest.raises(BlendError, match="subpolicies must list"):
        run(make_cfg(TINY + ["shaping=q_init"]), run_dir=tmp_path / "b")


def test_faded_warm_start_weight_follows_the_schedule(subpolicies):
    """shaping.prior_fade=[start, end]: weight 1 up to start, linear to 0 at end; the critic is residual + weight *
    prior, and a prior faded to 0 is not evaluated at all (it then costs nothing)."""
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.neural.losses import make_algorithm
    from blend_rl.shaping.baselines import SumQPrior
    from blend_rl.shaping.potentials import check_fade

    pols = [load_policy(subpolicies / n) for n in ("reach", "push")]
    prior = SumQPrior(pols, fade=[10, 30])
    assert [prior.at_frames(f) for f in (0, 10, 20, 25, 30, 40)] == [1.0, 1.0, 0.5, 0.25, 0.0, 0.0]
    step = SumQPrior(pols, fade=(5, 5))
    assert [step.at_frames(f) for f in (5, 6)] == [1.0, 0.0]
    assert SumQPrior(pols).at_frames(10**9) == 1.0  # no fade: the warm start stays
    for bad in ([10, 5], [1], "soon", [-1, 3]):
        with pytest.raises(ValueError, match="prior_fade"):
            check_fade(bad, "shaping.prior_fade")
    sig = pols[0].signature
    algo = make_algorithm(make_cfg(TINY).algo, sig, q_prior=prior)
    torch.manual_seed(3)
    obs, act = torch.randn(4, sig["observation_dim"]), torch.rand(4, sig["action_dim"]) * 4 - 2
    summed = pols[0].q(obs, act) + pols[1].q(obs, act)
    prior.at_frames(20)
    torch.testing.assert_close(algo.loss._q_all(algo.loss.qvalue_network_params, obs, act), 0.5 * summed.expand(2, 4))
    prior.at_frames(30)

    class Untouchable:
        def q_differentiable(self, *args):
            raise AssertionError("a prior at weight 0 was evaluated")

    prior.policies = [Untouchable()]
    q = algo.loss._q_all(algo.loss.qvalue_network_params, obs, act)
    assert torch.equal(q, torch.zeros(2, 4))  # the residual's output layer starts at zero


@pytest.mark.slow
def test_faded_warm_start_run_saves_its_weight_and_drops_a_spent_prior(subpolicies, tmp_path):
    """Mid-fade, policy.pt records the prior's weight and load_policy's Q uses it; faded out, the file holds no
    prior. The weight is logged to TensorBoard."""
    from blend_rl.neural.checkpoint import load_policy

    subs = _copy_subs(subpolicies, tmp_path / "subs")
    before = [load_policy(s) for s in subs]
    shaping = ["shaping=q_init", f"shaping.subpolicies=[{subs[0]},{subs[1]}]"]
    metrics = run(make_cfg(TINY + shaping + ["shaping.prior_fade=[80,240]"]), run_dir=tmp_path / "half")
    assert metrics["status"] == "completed"
    data = torch.load(tmp_path / "half" / "policy.pt", weights_only=True)
    assert data["q_prior_weight"] == 0.5  # 160 frames into a fade from 80 to 240
    loaded = load_policy(tmp_path / "half")
    torch.manual_seed(4)
    obs = torch.randn(6, loaded.signature["observation_dim"])
    act = torch.rand(6, loaded.signature["action_dim"]) * 4 - 2
    residual = torch.stack([net(obs, act) for net in loaded.q_nets]).min(0).values.squeeze(-1)
    torch.testing.assert_close(loaded.q(obs, act), residual + 0.5 * (before[0].q(obs, act) + before[1].q(obs, act)))
    acc = EventAccumulator(str(tmp_path / "half"), size_guidance={"scalars": 0})
    acc.Reload()
    weights = [e.value for e in acc.Scalars("shaping/prior_weight")]
    assert weights[0] == 1.0 and weights[-1] < 1.0

    metrics = run(make_cfg(TINY + shaping + ["shaping.prior_fade=[0,100]"]), run_dir=tmp_path / "spent")
    assert metrics["status"] == "completed"
    assert "q_prior" not in torch.load(tmp_path / "spent" / "policy.pt", weights_only=True)
    assert load_policy(tmp_path / "spent").prior == ()


def test_prior_fade_is_refused_where_there_is_no_warm_start(subpolicies, tmp_path):
    """The key fades q_init only: set with another mode (or a tabular run) it would do nothing, so it is refused."""
    with pytest.raises(BlendError, match="prior_fade"):
        run(
            make_cfg(
                TINY + ["shaping=value", f"shaping.subpolicies=[{subpolicies / 'reach'}]", "shaping.prior_fade=[0,100]"]
            ),
            run_dir=tmp_path / "a",
        )
    with pytest.raises(BlendError, match="prior_fade"):
        run(make_cfg(["experiment=taxi_blend", "shaping.prior_fade=[0,100]"]), run_dir=tmp_path / "b")
