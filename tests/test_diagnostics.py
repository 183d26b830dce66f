"""blend_rl.diagnostics on tiny real runs: Pusher SAC sub-policies, a reference policy and shaped learners."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch
from conftest import compose_config

from blend_rl import diagnostics
from blend_rl.run import run

torch.set_num_threads(1)
TINY = [
    "experiment=sac_gym",
    "env=pusher",
    "algo.hidden=[16,16]",
    "algo.batch_size=16",
    "algo.frames=120",
    "algo.init_random_frames=80",
    "algo.eval_every=60",
    "algo.eval_episodes=1",
    "algo.log_every=20",
    "env.time_limit=30",
    "checkpoint.every=60",
    "collector.frames_per_batch=20",
    "progress=false",
]
PLAY = {"episodes": 1, "env_seed": 3, "max_steps": 30}


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    """subs/{reach,push}, ref (the full reward), and sweep/seed<s>_<mode> for seeds 0, 1 x none, value, q_sum."""
    root = tmp_path_factory.mktemp("diag")
    for name in ("reach", "push"):
        run(compose_config(TINY + [f"env.subreward={name}"]), run_dir=root / "subs" / name)
    run(compose_config(TINY), run_dir=root / "ref")
    subs = f"[{root / 'subs' / 'reach'},{root / 'subs' / 'push'}]"
    for seed in (0, 1):
        for mode in ("none", "value", "q_sum"):
            shaping = [] if mode == "none" else [f"shaping={mode}", f"shaping.subpolicies={subs}"]
            run(compose_config(TINY + [f"seed={seed}", *shaping]), run_dir=root / "sweep" / f"seed{seed}_{mode}")
    return root


def _subs(study):
    return [str(study / "subs" / "reach"), str(study / "subs" / "push")]


@pytest.mark.slow
def test_critic_loss_per_mode_of_a_sweep(study):
    learners = diagnostics.study_learners(study / "sweep")
    assert list(learners) == ["none", "value"]  # q_sum is zero-shot: no critic trained
    assert learners["value"] == {s: study / "sweep" / f"seed{s}_value" for s in (0, 1)}
    loss = diagnostics.scalars(study / "sweep" / "seed0_value")["train/loss_qvalue"]
    text = diagnostics.critic_loss(learners)
    row = next(line for line in text.splitlines() if line.startswith("value "))
    # the per-seed online mean is the mean of the logged TD losses
    assert f"0: nan / {sum(v for _, v in loss) / len(loss):.3g}" in row and row.split()[1] == "0,1"
    assert re.search(r"^value\s+-?\d+\.\d\d -> +-?\d+\.\d\d", text, re.M)  # trained-on vs raw reward, value only
    assert not re.search(r"^none\s+-?\d+\.\d\d ->", text, re.M)
    with pytest.raises(diagnostics.BlendError, match="logged train/loss_qvalue"):
        diagnostics.critic_loss({"none": {0: study / "subs"}})


@pytest.mark.slow
def test_td_phases_means_per_phase(study, capsys):
    pattern = str(study / "sweep" / "seed{s}_value")
    assert (
        diagnostics.main(["td-phases", f"value={pattern}", "--seeds", "0", "1", "--phase", "20", "--frames", "120"])
        == 0
    )
    out = capsys.readouterr().out
    points = diagnostics.scalars(study / "sweep" / "seed1_value")["train/loss_qvalue"]
    last = [v for step, v in points if 100 < step <= 120]
    row = next(line for line in out.splitlines() if line.startswith("   1 value"))
    assert row.split()[-1] == f"{sum(last) / len(last):.2f}"
    assert "mean value" in out and "(seeds [0, 1])" in out
    with pytest.raises(SystemExit) as err:
        diagnostics.main(["td-phases", "value"])
    assert err.value.code == 2 and "give each learner as label=folder pattern" in capsys.readouterr().err


@pytest.mark.slow
def test_played_diagnostics_on_tiny_runs(study, capsys):
    cfg = diagnostics.compose("sac_gym", TINY[1:])
    ref, subs = str(study / "ref"), _subs(study)
    text = diagnostics.shaping_term(cfg, subs, ref, **PLAY)
    assert text.startswith("30 steps; raw reward mean") and "corr(V, Phi)" in text
    assert "V_reach std" in text and "V_push std" in text
    text = diagnostics.log_policy_term(cfg, subs, ref, **PLAY)
    assert text.startswith(f"30 transitions of {ref}'s episodes") and "  reach: alpha log pi" in text
    assert "corr(advantage, value-shaped)" in text
    with pytest.raises(diagnostics.BlendError, match="algo.demos=null: log-policy-term reads the run's demonst"):
        diagnostics.log_policy_term(cfg, subs, None, **PLAY)
    text = diagnostics.q_init_term(cfg, subs, ref, n_actions=4, **PLAY)
    assert text.startswith(f"30 steps played by {ref}") and "Spearman, 8 actions" in text
    assert re.search(r"cos\(grad_a Q, grad_a Q_prior\) at the played action: mean -?\d\.\d\d", text)
    player = str(study / "sweep" / "seed0_value")
    lines = diagnostics.oracle_term(cfg, ref, [player], **PLAY).splitlines()
    assert len(lines) == 2 and lines[0].startswith(f"{ref} (deterministic): 30 steps")
    assert lines[1].startswith(f"{player}: 30 steps") and "soft Bellman residual |delta| mean" in lines[1]
    # the command line: the same text, and a folder without policy.pt refused in one line
    assert (
        diagnostics.main(
            [
                "oracle-term",
                "--experiment",
                "sac_gym",
                "--set",
                *TINY[1:],
                "--reference",
                ref,
                "--players",
                player,
                "--episodes",
                "1",
                "--max-steps",
                "30",
            ]
        )
        == 0
    )
    assert capsys.readouterr().out.splitlines() == lines
    assert (
        diagnostics.main(
            [
                "q-init-term",
                "--experiment",
                "sac_gym",
                "--set",
                *TINY[1:],
                "--reference",
                str(study),
                "--subpolicies",
                *subs,
            ]
        )
        == 2
    )
    assert "no policy.pt there" in capsys.readouterr().err
