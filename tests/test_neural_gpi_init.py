"""The neural warm start shaping=gpi_init (blend_rl/shaping/baselines.py GPIPrior, blend_rl/neural/gpi.py
make_gpi_prior): the critic starts at max_i Q^{pi_i}_r = max_i (sum_j Psi_ij + H_i) exactly (SAC and soft Q), the
actor's gradient flows through it; a tiny Pusher run trains, resumes on the very prior it fitted, leaves the random
stream of its seed alone, and its policy.pt (format v2) stands alone and evaluates; v1 files still load; the
refusals."""

import json
import re
import shutil
from pathlib import Path

import pytest
import torch
from conftest import TINY_PUSHER, TINY_TAXI_BUDGET, compose_config
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from blend_rl.neural.files import load_file
from blend_rl.neural.networks import SuccessorCritics
from blend_rl.run import BlendError, run
from blend_rl.shaping.baselines import GPIPrior
from blend_rl.versioned import read_header

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
TINY = list(TINY_PUSHER)
GPI = ["shaping.gpi_frames=60", "shaping.gpi_steps=20", "shaping.gpi_batch_size=16", "shaping.gpi_hidden=[16]"]


@pytest.fixture(scope="module")
def subpolicies(tmp_path_factory):
    root = tmp_path_factory.mktemp("subs")
    for name in ("reach", "push"):
        run(compose_config(TINY + [f"env.subreward={name}"]), run_dir=root / name)
    return root


def random_critics(sig, n_policies=2, n_cumulants=2, seed=0):
    """Successor critics of random weights (one per sub-policy), frozen as make_gpi_prior leaves them."""
    torch.manual_seed(seed)
    return [
        SuccessorCritics(sig, n_cumulants, hidden=[8], activation="tanh").eval().requires_grad_(False)
        for _ in range(n_policies)
    ]


def by_hand(critics, x):
    """max_i (sum_j Psi_ij(x) + H_i(x)), every net called by itself (x: the nets' input)."""
    return torch.stack([sum(net(x) for net in c.nets[:-1]) + c.nets[-1](x) for c in critics]).max(0).values


def test_sac_critic_starts_at_the_max_of_the_gpi_task_values():
    """Every Q-net of the composite (online and target) is max_i sum_j Psi_ij + H_i at step 0 (the residual's
    output layer is zero), and the actor's gradient is the prior's."""
    from blend_rl.neural.losses import make_algorithm

    cfg = compose_config(TINY)
    sig = {
        "observation_key": "observation",
        "observation_dim": 23,
        "action_kind": "continuous",
        "action_dim": 7,
        "action_low": [-2.0] * 7,
        "action_high": [2.0] * 7,
    }
    critics = random_critics(sig)
    algo = make_algorithm(cfg.algo, sig, q_prior=GPIPrior(critics))
    torch.manual_seed(1)
    obs, act = torch.randn(5, 23), torch.rand(5, 7) * 4 - 2
    expected = by_hand(critics, torch.cat([obs, act], -1)).squeeze(-1)
    # the max is not one sub-policy's everywhere: the rule matters in this batch
    each = torch.stack([c.task_value(obs, act) for c in critics])
    assert len(set(each.argmax(0).tolist())) == 2
    for params in (algo.loss.qvalue_network_params, algo.loss.target_qvalue_network_params):
        torch.testing.assert_close(algo.loss._q_all(params, obs, act), expected.expand(2, 5))
    act = act.requires_grad_(True)
    algo.loss._q_all(algo.loss._cached_detached_qvalue_params, obs, act).min(0)[0].sum().backward()
    ref = act.detach().clone().requires_grad_(True)
    by_hand(critics, torch.cat([obs, ref], -1)).sum().backward()
    assert act.grad.abs().sum() > 0
    torch.testing.assert_close(act.grad, ref.grad)


def test_soft_q_critic_and_behaviour_start_at_the_max_of_the_gpi_task_values():
    """Soft Q (discrete): the loss's Q-values and the greedy Boltzmann action are those of max_i Q^{pi_i}_r."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from blend_rl.neural.losses import make_algorithm

    cfg = compose_config(["experiment=sac_gym", "algo=soft_q", "env=taxi_onehot", "algo.hidden=[16]"])
    sig = {"observation_key": "observation", "observation_dim": 12, "action_kind": "discrete", "n_actions": 6}
    critics = random_critics(sig, n_policies=3, n_cumulants=2, seed=3)
    algo = make_algorithm(cfg.algo, sig, q_prior=GPIPrior(critics))
    obs = torch.eye(12)
    expected = by_hand(critics, obs)  # (12, 6)
    td = TensorDict({"observation": obs}, [12])
    for params in (algo.loss.qvalue_network_params, algo.loss.target_qvalue_network_params):
        torch.testing.assert_close(algo.loss._q(td, params), expected)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        action = algo.policy(td.clone()).get("action")
    assert torch.equal(action, expected.argmax(-1))


def test_gpi_prior_fades_like_the_q_init_prior():
    sig = {"observation_key": "observation", "observation_dim": 3, "action_kind": "discrete", "n_actions": 2}
    critics = random_critics(sig)
    prior = GPIPrior(critics, fade=[10, 30])
    obs, q = torch.randn(4, 3), torch.zeros(4, 2)
    assert prior.at_frames(10) == 1.0 and prior.at_frames(20) == 0.5
    torch.testing.assert_close(prior.add_to(q, obs), 0.5 * by_hand(critics, obs))
    assert prior.at_frames(30) == 0.0 and prior.add_to(q, obs) is q  # faded out: the critics are not evaluated
    with pytest.raises(ValueError, match="shaping=gpi_init needs at least one sub-policy"):
        GPIPrior([])


def test_gpi_init_is_in_the_registry_and_has_its_conf_file():
    import yaml

    from blend_rl.shaping.modes import REGISTRY, check_modes, needs

    mode = REGISTRY["gpi_init"]
    assert mode.kind == "warm_start" and mode.tabular and mode.neural and mode.keeps_optimal_policy
    assert needs("gpi_init", "subpolicies") and needs("gpi_init", "evaluations")
    assert check_modes(["gpi_init"], "neural") == ["gpi_init"]
    conf = yaml.safe_load((REPO / "conf" / "shaping" / "gpi_init.yaml").read_text())
    assert conf["modes"] == ["gpi_init"]
    cfg = compose_config(["experiment=pusher_blend", "shaping.modes=[gpi_init]"])
    assert list(cfg.shaping.modes) == ["gpi_init"] and cfg.runner == "neural_blend"


def test_gpi_init_without_subpolicies_is_refused_in_one_line(tmp_path):
    message = (
        "shaping.subpolicies must list the sub-policies' run folders for a neural run, e.g. "
        "shaping.subpolicies=[outputs/reach_run,outputs/push_run] (produce each with "
        "`python train.py experiment=sac_gym env=<env> env.subreward=<name>`)"
    )
    with pytest.raises(BlendError, match=f"^{re.escape(message)}$"):
        run(compose_config(TINY + ["shaping=gpi_init"]), run_dir=tmp_path / "run")
    assert not (tmp_path / "run" / "gpi_critics.pt").exists()
    weights = (
        "shaping.weights=[1.0, 1.0] applies to the potentials ['value', 'value_corrected'], but "
        "shaping.modes=['gpi_init']: use one of them, or drop shaping.weights (null)"
    )
    with pytest.raises(BlendError, match=f"^{re.escape(weights)}$"):
        run(
            compose_config(TINY + ["shaping=gpi_init", "shaping.subpolicies=[a,b]", "shaping.weights=[1.0,1.0]"]),
            run_dir=tmp_path / "w",
        )


def first_returns(folder):
    """The returns of the first two training episodes (the random phase of TINY: 80 frames, 40 steps each)."""
    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    acc.Reload()
    return [e.value for e in acc.Scalars("train/episode_return")][:2]


@pytest.mark.slow
def test_gpi_init_trains_resumes_and_its_policy_file_stands_alone(subpolicies, tmp_path):
    """A gpi_init run fits its critics (the cost in metrics.json), trains the residual, draws the same random phase
    as the unshaped run of its seed; a run resumed to a longer budget goes on with the critics it saved (the same
    as an uninterrupted run's: the fit is seeded); policy.pt carries them, loads without the sub-policy folders,
    and evaluate.py plays it."""
    from blend_rl.experiments.drum_trajopt import evaluate_run
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.neural.gpi import GPI_CRITICS_FILE

    for name in ("reach", "push"):
        shutil.copytree(subpolicies / name, tmp_path / "subs" / name)
    subs = f"[{tmp_path / 'subs' / 'reach'},{tmp_path / 'subs' / 'push'}]"
    over = TINY + ["shaping=gpi_init", f"shaping.subpolicies={subs}"] + GPI
    full = run(compose_config(over), run_dir=tmp_path / "full")
    assert full["status"] == "completed" and list(full["modes"]) == ["gpi_init"] and full["frames"] == 160
    assert full["gpi_init"]["frames"] == 60 and full["gpi_init"]["updates"] == 40
    assert full["gpi_init"]["cumulants"] == ["reach", "push"] and full["updates"] > 0
    run(compose_config(TINY), run_dir=tmp_path / "none")
    none = first_returns(tmp_path / "none")
    assert len(none) == 2 and first_returns(tmp_path / "full") == none  # fitting the critics drew nothing of the run

    # interrupted at 120 frames, resumed to 160: the critics are read back, not fitted again
    half = run(compose_config(over + ["algo.frames=120"]), run_dir=tmp_path / "half")
    assert half["status"] == "completed" and half["frames"] == 120
    saved = tmp_path / "half" / GPI_CRITICS_FILE
    stamp = saved.stat().st_mtime_ns
    again = run(compose_config(over + [f"resume={tmp_path / 'half'}"]), run_dir=tmp_path / "ignored")
    assert again["frames"] == 160 and again["resumed_from"] == 120 and again["gpi_init"] == half["gpi_init"]
    assert saved.stat().st_mtime_ns == stamp
    a, b = load_file(saved), load_file(tmp_path / "full" / GPI_CRITICS_FILE)
    for ca, cb in zip(a["critics"], b["critics"], strict=True):
        assert ca["state"].keys() == cb["state"].keys()
        assert all(torch.equal(ca["state"][k], cb["state"][k]) for k in ca["state"])

    # policy.pt stands alone: Q = residual + max_i Q^{pi_i}_r with the saved critics
    shutil.rmtree(tmp_path / "subs")
    loaded = load_policy(tmp_path / "full")
    assert read_header(loaded.source) == ("blend_rl.neural_policy", 2) and len(loaded.gpi_prior) == 2
    assert loaded.has_prior and not loaded.prior
    critics = [SuccessorCritics.from_payload(d) for d in b["critics"]]
    torch.manual_seed(2)
    obs = torch.randn(6, loaded.signature["observation_dim"])
    act = torch.rand(6, loaded.signature["action_dim"]) * 4 - 2
    residual = torch.stack([net(obs, act) for net in loaded.q_nets]).min(0).values.squeeze(-1)
    prior = by_hand(critics, torch.cat([obs, act], -1)).squeeze(-1)
    torch.testing.assert_close(loaded.q(obs, act), residual + prior)
    assert residual.abs().max() > 0  # the residual learned (it starts at exactly 0)
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        eval_cfg = compose(
            config_name="evaluate", overrides=[f"run={tmp_path / 'full'}", "episodes=2", "progress=false"]
        )
    ev = evaluate_run(eval_cfg)
    assert ev["algo"] == "sac" and ev["episodes"] == 2 and len(ev["returns"]) == 2
    assert json.loads((tmp_path / "full" / "evaluate" / "pusher_0" / "eval.json").read_text())["episodes"] == 2


@pytest.mark.slow
def test_gpi_init_with_discrete_subpolicies_on_taxi(tmp_path):
    """Soft Q on one-hot Taxi: a gpi_init run trains; its policy.pt reloads with Q = residual + max_i Q^{pi_i}_r."""
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.neural.gpi import GPI_CRITICS_FILE

    tiny = ["experiment=sac_gym", "algo=soft_q", "env=taxi_onehot", *TINY_TAXI_BUDGET]
    for name in ("walls", "task"):
        run(compose_config(tiny + [f"env.subreward={name}"]), run_dir=tmp_path / name)
    subs = f"[{tmp_path / 'walls'},{tmp_path / 'task'}]"
    gpi = ["shaping.gpi_frames=50", "shaping.gpi_steps=10", "shaping.gpi_batch_size=16"]
    metrics = run(compose_config(tiny + ["shaping=gpi_init", f"shaping.subpolicies={subs}"] + gpi), tmp_path / "c")
    assert metrics["status"] == "completed" and metrics["gpi_init"]["frames"] == 50
    loaded = load_policy(tmp_path / "c")
    critics = [SuccessorCritics.from_payload(d) for d in load_file(tmp_path / "c" / GPI_CRITICS_FILE)["critics"]]
    obs = torch.eye(loaded.signature["observation_dim"])[:40]
    torch.testing.assert_close(loaded.q_all(obs), loaded.q_nets[0](obs) + by_hand(critics, obs))


def test_version_1_policy_files_still_load_and_other_versions_are_refused(tmp_path):
    """policy.pt version 2 adds gpi_prior; version 1 files (the shipped drum policy's pre-helper ``.v1`` header, and
    the helper's ``version: 1``) load as before; another version is refused naming the versions read."""
    from blend_rl.neural.saved_policy import POLICY_FILE, PolicyError, load_policy

    shipped = REPO / "data" / "drum" / "policy"
    data = load_file(shipped / POLICY_FILE)
    assert read_header(data) == ("blend_rl.neural_policy", 1) and "gpi_prior" not in data
    loaded = load_policy(shipped)
    assert loaded.gpi_prior == () and not loaded.has_prior
    body = {k: v for k, v in data.items() if k not in ("format", "version")}
    for version, folder in ((1, "v1"), (3, "v3")):
        (tmp_path / folder).mkdir()
        torch.save({"format": "blend_rl.neural_policy", "version": version, **body}, tmp_path / folder / POLICY_FILE)
    assert load_policy(tmp_path / "v1").gpi_prior == ()
    with pytest.raises(PolicyError, match=r"of format version 3, this code reads version 1, 2 of blend_rl.neural_po"):
        load_policy(tmp_path / "v3")


@pytest.mark.slow
def test_pusher_blend_runs_gpi_init_and_passes_each_option_to_its_modes(tmp_path):
    """experiment=pusher_blend shaping.modes=[value,gpi_init]: the nested gpi_init run is warm-started (its critics'
    cost in its metrics.json); shaping.weights reach the potential only, shaping.prior_fade the warm start only."""
    from blend_rl.config import load_saved_config

    over = ["experiment=pusher_blend", "shaping.modes=[value,gpi_init]", *TINY[2:], *GPI]
    over += ["shaping.weights=[0.5,1.0]", "shaping.prior_fade=[0,100]"]
    metrics = run(compose_config(over), run_dir=tmp_path)
    assert metrics["status"] == "completed" and list(metrics["modes"]) == ["value", "gpi_init"]
    child = json.loads((tmp_path / "modes" / "gpi_init" / "metrics.json").read_text())
    assert child["gpi_init"]["frames"] == 60 and (tmp_path / "modes" / "gpi_init" / "gpi_critics.pt").is_file()
    value = load_saved_config(tmp_path / "modes" / "value" / ".hydra" / "config.yaml").shaping
    warm = load_saved_config(tmp_path / "modes" / "gpi_init" / ".hydra" / "config.yaml").shaping
    assert list(value.weights) == [0.5, 1.0] and value.prior_fade is None
    assert warm.weights is None and list(warm.prior_fade) == [0, 100]
    with pytest.raises(BlendError, match=r"^shaping.weights=\[0.5\] has 1 entries for 2 sub-policies"):
        run(compose_config([*over[:-2], "shaping.weights=[0.5]"]), run_dir=tmp_path / "bad")
