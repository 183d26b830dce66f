"""Entropy-corrected warm start and Q-sum: sum_i Q_i - (n - 1) Q_0 counts the entropy bonus once."""

import pytest
import torch
from omegaconf import OmegaConf

from blend_rl.envs.taxi import SubRewards, build_taxi_model
from blend_rl.shaping.potentials import composite_specs, q_prior, zero_shot_q
from blend_rl.tabular.evaluation import greedy, optimal_return, policy_return
from blend_rl.tabular.soft_vi import soft_value_iteration

ALPHA, GAMMA = 0.1, 0.99


@pytest.fixture(scope="module")
def exact_taxi():
    model = build_taxi_model()
    split = SubRewards(OmegaConf.to_container(OmegaConf.load("conf/env/taxi.yaml").subrewards), model)
    w = torch.tensor(split.weight_matrix(model.term_names), dtype=torch.float64)
    w = torch.cat([w, torch.zeros(1, w.shape[1], dtype=torch.float64)])  # + the zero reward
    q, _ = soft_value_iteration(model, torch.einsum("sakt,lt->lsak", model.term_stack(), w), ALPHA, GAMMA, tol=1e-9)
    return model, q[:-1], q[-1]


def test_corrected_q_sum_acts_optimally_on_deterministic_taxi(exact_taxi):
    model, sub_q, zero_q = exact_taxi
    full = model.reward()
    opt = optimal_return(model, full)
    corrected = policy_return(model, full, greedy(zero_shot_q("q_sum", sub_q, zero_q, entropy_correction=True))[None])
    plain = policy_return(model, full, greedy(zero_shot_q("q_sum", sub_q, zero_q))[None])
    assert corrected.item() == pytest.approx(opt, abs=1e-9)
    assert plain.item() < opt - 1  # the n-fold entropy bonus misleads the plain sum


def test_correction_vanishes_for_one_subpolicy(exact_taxi):
    _, sub_q, zero_q = exact_taxi
    torch.testing.assert_close(q_prior(sub_q[:1], zero_q, True), sub_q[0], rtol=0, atol=0)
    # and it is exactly (n - 1) Q_0 for n = 2
    torch.testing.assert_close(q_prior(sub_q, zero_q, True), sub_q.sum(0) - zero_q)


def test_corrected_warm_start_table(exact_taxi):
    _, sub_q, zero_q = exact_taxi
    ones = torch.ones(4, dtype=torch.float64)
    _, q0 = composite_specs(["q_init", "none"], ones, sub_q, zero_q, ALPHA, GAMMA, entropy_correction=True)
    torch.testing.assert_close(q0[0], sub_q.sum(0) - zero_q)
    assert q0[1].abs().max() == 0
    _, q0_plain = composite_specs(["q_init"], ones, sub_q, zero_q, ALPHA, GAMMA)
    torch.testing.assert_close(q0_plain[0], sub_q.sum(0))


def test_correction_needs_the_zero_reward_table(exact_taxi):
    _, sub_q, _ = exact_taxi
    with pytest.raises(ValueError, match="zero-reward"):
        q_prior(sub_q, None, True)


@pytest.mark.slow
def test_pusher_blend_corrects_only_q_init_and_trains_the_zero_reward_policy(tmp_path):
    """experiment=pusher_blend shaping.entropy_correction=true: the zero-reward sub-policy is trained (Q_0), the
    nested q_init run is corrected and reads it, the nested none run is not corrected (it would refuse the key)."""
    from conftest import TINY_PUSHER, compose_config

    from blend_rl.config import load_saved_config
    from blend_rl.run import BlendError, run

    over = ["experiment=pusher_blend", "shaping.modes=[none,q_init]", *TINY_PUSHER[2:]]
    metrics = run(compose_config([*over, "shaping.entropy_correction=true"]), run_dir=tmp_path)
    assert metrics["status"] == "completed" and list(metrics["modes"]) == ["none", "q_init"]
    assert (tmp_path / "subpolicies" / "zero" / "policy.pt").is_file()
    saved = {
        m: load_saved_config(tmp_path / "modes" / m / ".hydra" / "config.yaml").shaping for m in ("none", "q_init")
    }
    assert saved["q_init"].entropy_correction is True
    assert saved["q_init"].zero_reward == str(tmp_path / "subpolicies" / "zero")
    assert saved["none"].entropy_correction is False
    with pytest.raises(
        BlendError, match=r"^shaping.entropy_correction=true corrects the priors of \['q_init', 'q_sum'\]"
    ):
        run(
            compose_config(
                [
                    "experiment=pusher_blend",
                    "shaping.modes=[none,value]",
                    *TINY_PUSHER[2:],
                    "shaping.entropy_correction=true",
                ]
            ),
            run_dir=tmp_path / "bad",
        )
