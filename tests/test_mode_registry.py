"""The composition-mode registry, what modes need, and the checks on loaded sub-policies."""

from pathlib import Path

import pytest
import torch
import yaml
from conftest import compose_config
from omegaconf import OmegaConf

from blend_rl import report
from blend_rl.envs.taxi import SubRewards, build_taxi_model
from blend_rl.experiments.taxi_blend import check_options
from blend_rl.shaping import potentials
from blend_rl.shaping.factory import check_neural_options, learner_checks
from blend_rl.shaping.modes import KINDS, NEEDS, REGISTRY, TABULAR_MODES, check_modes, needs
from blend_rl.tabular.algos import TabularSoftQLearning, uniform_start
from blend_rl.tabular.store import SubPolicies, SubPolicyError, load_subpolicies, subpolicy_signature

REPO = Path(__file__).resolve().parents[1]


def test_every_mode_has_one_conf_file_and_a_consistent_entry():
    for name, mode in REGISTRY.items():
        assert (REPO / "conf" / "shaping" / f"{name}.yaml").is_file()
        assert list(compose_config([f"shaping={name}"]).shaping.modes) == [name]  # (none: the schema's default)
        assert mode.kind in KINDS and set(mode.needs) <= set(NEEDS) and (mode.tabular or mode.neural)
        assert mode.description
    all_modes = yaml.safe_load((REPO / "conf" / "shaping" / "all.yaml").read_text())["modes"]
    assert all_modes == list(TABULAR_MODES)


def test_learners_and_report_read_the_registry():
    assert potentials.MODES == TABULAR_MODES
    assert set(potentials.LEARNING_MODES) | set(potentials.ZERO_SHOT_MODES) == set(TABULAR_MODES)
    assert set(report.MODE_ORDER) == set(REGISTRY) and set(report.ZERO_SHOT) == {"q_sum", "max_q", "gpi"}
    assert needs("gpi", "evaluations") and not needs("max_q", "evaluations") and needs("value_corrected", "zero")


def test_mode_availability_is_checked_per_learner():
    assert check_modes(["none", "gpi"], "tabular") == ["none", "gpi"]
    assert check_modes(["gpi"], "neural") == ["gpi"]  # neural GPI: blend_rl/neural/gpi.py
    with pytest.raises(ValueError, match="'advantage' is not available for tabular runs"):
        check_modes(["advantage"], "tabular")
    with pytest.raises(ValueError, match="unknown shaping mode"):
        check_modes(["gpj"], "tabular")


def test_options_no_selected_mode_reads_are_refused():
    sh = OmegaConf.create({"weights": [0, 1], "scale_fade": None, "entropy_correction": False})
    with pytest.raises(ValueError, match="shaping.weights=.*applies to the potentials"):
        check_options(sh, ["none", "q_init"])
    check_options(sh, ["value"])
    with pytest.raises(ValueError, match="entropy_correction=true corrects"):
        check_options(OmegaConf.create({"entropy_correction": True}), ["value"])
    with pytest.raises(ValueError, match=r"shaping.weights=\[1, 1\] applies to the potentials .* shaping.modes=\[\]"):
        check_neural_options(OmegaConf.create({"weights": [1, 1]}))
    check_neural_options(OmegaConf.create({"modes": ["value_corrected"], "weights": [1, 1], "scale_fade": [0, 9]}))


def test_neural_gpi_keys_changed_on_a_tabular_run_are_refused():
    sh = OmegaConf.create({"gpi_frames": 2000, "gpi_steps": 50, "gpi_hidden": [16], "gpi_lr": 1.0e-3})
    message = (
        "shaping.gpi_steps=50, shaping.gpi_hidden=[16]: neural GPI options only (its successor critics); tabular "
        "gpi evaluates the sub-policies exactly (soft VI) or by tables learned beside them (soft Q), so they would "
        "do nothing: drop them on a tabular run"
    )
    with pytest.raises(ValueError) as err:
        check_options(sh, ["gpi"])
    assert str(err.value) == message
    # the shared defaults (as every composed tabular config carries them) pass
    defaults = OmegaConf.create(
        {"gpi_frames": 2000, "gpi_steps": 2000, "gpi_batch_size": 256, "gpi_hidden": [64, 64]}
        | {"gpi_lr": 1.0e-3, "gpi_tau": 0.01, "entropy_correction": False}
    )
    check_options(defaults, ["none", "gpi"])


def test_a_composed_tabular_gpi_run_refuses_a_neural_gpi_key_before_any_work(tmp_path):
    from blend_rl.experiments.taxi_blend import run_taxi_blend

    shipped = compose_config(["experiment=taxi_blend", "shaping=gpi"])
    check_options(shipped.shaping, list(shipped.shaping.modes))  # conf/shaping/gpi.yaml's own values pass
    cfg = compose_config(["experiment=taxi_blend", "shaping=gpi", "shaping.gpi_tau=0.5"])
    with pytest.raises(ValueError, match=r"^shaping.gpi_tau=0.5: neural GPI options only \(its successor critics\); "):
        run_taxi_blend(cfg, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def _saved(tmp_path, model, split, alpha=0.1, gamma=0.99):
    S, A = model.n_states, model.n_actions
    subs = SubPolicies(
        names=["walls", "task"],
        q=torch.zeros(2, S, A),
        zero_q=torch.zeros(S, A),
        alpha=alpha,
        gamma=gamma,
        algo="soft_vi",
        steps=1,
        env={"signature": subpolicy_signature(model, split)},
        evals=torch.zeros(2, 3, S, A),
        start="uniform",
    )
    subs.save(tmp_path)
    return tmp_path


def test_loaded_subpolicies_must_match_alpha_gamma_and_layout(tmp_path, thesis_split):
    model = build_taxi_model()
    sig = subpolicy_signature(model, SubRewards(thesis_split, model))
    run_dir = _saved(tmp_path, model, SubRewards(thesis_split, model))
    kw = dict(names=["walls", "task"], signature=sig)
    back = load_subpolicies(run_dir, alpha=0.1, gamma=0.99, **kw)
    assert back.evals.shape == (2, 3, 500, 6) and back.start == "uniform"
    with pytest.raises(SubPolicyError, match=r"alpha=0.1, gamma=0.99; this run uses alpha=0.2, gamma=0.99"):
        load_subpolicies(run_dir, alpha=0.2, gamma=0.99, **kw)
    with pytest.raises(SubPolicyError, match=r"gamma=0.99; this run uses alpha=0.1, gamma=0.9"):
        load_subpolicies(run_dir, alpha=0.1, gamma=0.9, **kw)
    other = dict(sig, n_states=501)
    with pytest.raises(SubPolicyError, match=r"another shape \(n_states 500 there, 501 here\)"):
        load_subpolicies(run_dir, alpha=0.1, gamma=0.99, names=["walls", "task"], signature=other)


def test_neural_loads_check_the_learners_gamma_and_fixed_alpha():
    cfg = OmegaConf.create({"algo": {"gamma": 0.98, "alpha": 0.2, "learn_alpha": False}})
    assert learner_checks(cfg) == {"gamma": 0.98, "alpha": 0.2}
    cfg.algo.learn_alpha = True  # a learned temperature moves: only the discount must match
    assert learner_checks(cfg) == {"gamma": 0.98}


def test_uniform_subpolicy_starts_cover_every_nonterminal_state():
    model = build_taxi_model()
    u = uniform_start(model)
    assert int((u > 0).sum()) == 400  # 25 taxi cells x 4 destinations x (3 other places + in the taxi)
    assert torch.allclose(u[u > 0], torch.full((400,), 1 / 400, dtype=u.dtype))
    assert bool(((model.start > 0) <= (u > 0)).all())  # Taxi's own starts are among them
    cfg = OmegaConf.create(
        {"alpha": 0.1, "gamma": 0.99, "subpolicy_steps": 1, "steps": 1, "subpolicy_start": "uniform"}
    )
    algo = TabularSoftQLearning(cfg, model)
    assert torch.equal(algo._sub_model.start, u) and torch.equal(algo.model.start, model.start)
    cfg.subpolicy_start = "everywhere"
    with pytest.raises(ValueError, match="subpolicy_start='everywhere'"):
        TabularSoftQLearning(cfg, model)
