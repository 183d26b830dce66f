"""bench/taxi_blending.py --gpi-errors: zero-shot GPI on learned evaluation tables against GPI on the exact
evaluation of the same sub-policies (which part of its gap to the optimum is the tables', which the policies'), and
the bench's one-line refusal of an unknown ``--envs`` / ``--sources`` entry."""

import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))

import taxi_blending as bench  # noqa: E402

from blend_rl.envs.taxi import SubRewards  # noqa: E402
from blend_rl.experiments.taxi_blend import make_model  # noqa: E402
from blend_rl.shaping.potentials import gpi_table  # noqa: E402
from blend_rl.tabular.algos import uniform_start  # noqa: E402
from blend_rl.tabular.evaluation import optimal_return  # noqa: E402


@pytest.fixture(scope="module")
def taxi():
    cfg = bench.config(["env=taxi", "algo=soft_vi"])
    model = make_model(cfg.env)
    split = SubRewards(OmegaConf.to_container(cfg.env.subrewards), model)
    return model, split, bench.exact_subpolicies("taxi")


def test_exact_tables_have_no_error_and_gpi_is_optimal(taxi):
    model, split, subs = taxi
    row = bench.gpi_errors_of(model, split, subs)
    assert (
        row["v_err_live"] < 1e-6 and abs(row["over_path"]) < 1e-6 and row["wrong_path"] == 0 == row["untouched_wrong"]
    )
    opt = optimal_return(model, model.reward())
    assert abs(row["learned"] - opt) < 1e-6 and abs(row["exact_eval"] - opt) < 1e-6
    assert 0 < row["path_states"] < int((uniform_start(model) > 0).sum())


def test_corrupted_tables_are_blamed_on_the_tables(taxi):
    model, split, subs = taxi
    evals = subs.evals.clone()
    starts = model.start > 0
    evals[:, -1, starts, 0] += 1000.0  # every sub-policy's table now prefers action 0 (south) at the start states
    row = bench.gpi_errors_of(model, split, replace(subs, evals=evals))
    opt = optimal_return(model, model.reward())
    assert abs(row["exact_eval"] - opt) < 1e-6  # the sub-policies are still exact
    assert row["learned"] < opt - 1.0
    assert row["over_path"] > 900.0 and row["wrong_path"] > 0 and row["untouched_wrong"] == 0


def test_wrong_picks_from_never_updated_entries_are_counted(taxi):
    model, split, subs = taxi
    evals = subs.evals.clone()
    evals[:, -1] -= 100.0  # every learned value now below 0, none of them exactly 0
    starts = torch.nonzero(model.start > 0).flatten()[:5]
    worst = gpi_table(subs.evals)[starts].argmin(-1)  # a wrong action at each of these starts
    evals[:, :, starts, worst] = 0.0  # "never updated": the initial 0, now above every other value there
    row = bench.gpi_errors_of(model, split, replace(subs, evals=evals))
    assert row["untouched_wrong"] == 5 and row["wrong_path"] >= 5


def test_greedy_occupancy_holds_the_starts_and_is_closed_under_the_policy(taxi):
    model, _, _ = taxi
    actions = torch.randint(0, model.prob.shape[1], (model.n_states,), generator=torch.Generator().manual_seed(0))
    seen = bench.greedy_occupancy(model, actions)
    assert bool(seen[model.start > 0].all())
    s = torch.arange(model.n_states)
    p, ns, term = model.prob[s, actions], model.next_state[s, actions], model.terminated[s, actions]
    # a random policy rarely ends an episode within the limit: every live outcome of a reached state is reached
    for st in torch.nonzero(seen).flatten()[:200]:
        for k in range(p.shape[1]):
            if p[st, k] > 0 and not term[st, k]:
                assert seen[ns[st, k]], (int(st), k)


@pytest.mark.parametrize("args", [["--gpi-errors", "--envs", "taxi,noisy"], ["--sources", "exact,lerned"]])
def test_unknown_env_or_source_is_refused_in_one_line_before_work(args, capsys):
    with pytest.raises(SystemExit) as e:
        bench.main(args)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "unknown" in err and ("taxi,taxi_noisy" in err or "exact,learned,uniform" in err)
