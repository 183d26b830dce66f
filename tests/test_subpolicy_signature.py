"""Tabular sub-policies are reused only by a run with the same dynamics, reward terms and sub-reward weights.

The signature saved in ``subpolicies.pt`` (blend_rl/tabular/store.py) fingerprints the transition model and each
reward term's values, and holds the sub-reward weights; a run that differs is refused with the difference named.
"""

import pytest
import torch
from conftest import compose_config

from blend_rl.envs.taxi import SubRewards
from blend_rl.errors import BlendError
from blend_rl.tabular.store import SUBPOLICY_FILE, signature_problems, subpolicy_signature

VI = [
    "algo=soft_vi",
    "algo.iterations=3",
    "algo.subpolicy_tol=1e-3",
    "shaping=value",
    "progress=false",
    "logger.backends=[]",
]


def test_signature_tells_dynamics_rewards_and_weights_apart(taxi_model, noisy_taxi_model, thesis_split):
    from blend_rl.envs.taxi import build_taxi_model

    base = subpolicy_signature(taxi_model, SubRewards(thesis_split, taxi_model))
    assert base == subpolicy_signature(taxi_model, SubRewards(thesis_split, taxi_model))
    assert signature_problems(base, base) == []

    noisy = subpolicy_signature(noisy_taxi_model, SubRewards(thesis_split, noisy_taxi_model))
    assert noisy["transitions"] != base["transitions"]
    assert any("other dynamics" in p for p in signature_problems(base, noisy))

    soft_walls = build_taxi_model(rainy_probability=1.0, wall_penalty=-1.0)
    other = subpolicy_signature(soft_walls, SubRewards(thesis_split, soft_walls))
    assert other["transitions"] == base["transitions"] and other["term_values"]["wall"] != base["term_values"]["wall"]
    assert signature_problems(base, other, {"wall_penalty": -100.0}, {"wall_penalty": -1.0}) == [
        "they were trained on another reward: reward term(s) ['wall'] take other values (env.wall_penalty -100.0 "
        "there, -1.0 here)"
    ]

    moved = {"walls": {"wall": 1.0, "illegal": 1.0}, "task": {"move": 1.0, "dropoff": 1.0}}
    reweighted = subpolicy_signature(taxi_model, SubRewards(moved, taxi_model))
    assert signature_problems(base, reweighted) == [
        "their sub-rewards weigh the reward terms differently (env.subrewards: task.illegal 1.0 there, None here; "
        "walls.illegal None there, 1.0 here)"
    ]

    old = {k: base[k] for k in ("n_states", "n_actions", "terms", "time_limit")}  # what older files saved
    assert "no fingerprint" in signature_problems(old, base)[0]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from blend_rl.run import run

    folder = tmp_path_factory.mktemp("subs")
    run(compose_config(VI), run_dir=folder)
    assert (folder / SUBPOLICY_FILE).is_file()
    return folder


@pytest.mark.slow
@pytest.mark.parametrize(
    "overrides, difference",
    [
        (
            ["env.wall_penalty=-1"],
            "reward term(s) ['wall'] take other values (env.wall_penalty -100.0 there, -1.0 here)",
        ),
        (
            ["env=taxi_noisy"],
            "they were trained on other dynamics: the transition model differs (env.rainy_probability "
            "1.0 there, 0.9 here)",
        ),
        (
            ["~env.subrewards.task.illegal", "+env.subrewards.walls.illegal=1.0"],
            "their sub-rewards weigh the reward terms differently (env.subrewards: task.illegal 1.0 there, None here; "
            "walls.illegal None there, 1.0 here)",
        ),
    ],
)
def test_reuse_with_another_reward_or_dynamics_is_refused(trained, tmp_path, overrides, difference):
    from blend_rl.run import run

    with pytest.raises(BlendError) as err:
        run(compose_config(VI + overrides + [f"shaping.subpolicies_from={trained}"]), run_dir=tmp_path)
    assert f"sub-policies in {trained} do not fit this run: " in str(err.value)
    assert difference in str(err.value)


@pytest.mark.slow
def test_reuse_with_the_same_env_is_accepted(trained, tmp_path):
    from blend_rl.run import run

    metrics = run(compose_config(VI + [f"shaping.subpolicies_from={trained}"]), run_dir=tmp_path)
    assert metrics["subpolicies"]["source"] == str(trained)
    saved = torch.load(trained / SUBPOLICY_FILE, weights_only=True)
    assert set(saved["env"]["signature"]) >= {"transitions", "term_values", "subrewards"}
