"""Bad values are refused before any work, with one line naming the key, the value and the fix (blend_rl/validate.py).

In-process: compose the config as ``train.py`` would and validate it. Subprocess (slow): ``train.py`` prints the
one line, exits 2 and creates no run folder (the check runs in a Hydra callback before the folder exists).
"""

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import compose_config

from blend_rl.errors import BlendError
from blend_rl.validate import validate_config

REPO = Path(__file__).resolve().parents[1]
SAC = ["experiment=sac_gym"]
DRUM = ["experiment=drum_sac"]


def refused(overrides) -> str:
    cfg = compose_config(overrides)
    with pytest.raises(BlendError) as err:
        validate_config(cfg)
    return str(err.value)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (
            ["algo.steps=-10"],
            "algo.steps=-10 must be > 0: set a positive budget of env steps per learner such as algo.steps=150000",
        ),
        (
            ["algo.subpolicy_steps=-5"],
            "algo.subpolicy_steps=-5 must be > 0: set a positive budget of env steps per "
            "sub-policy such as algo.subpolicy_steps=300000",
        ),
        (
            SAC + ["algo.frames=-5"],
            "algo.frames=-5 must be > 0: set a positive budget of env frames such as algo.frames=100000",
        ),
        (
            ["algo.eval_every=0"],
            "algo.eval_every=0 must be > 0: set a positive evaluation interval in env steps such as "
            "algo.eval_every=1000",
        ),
        (["algo.gamma=1.5"], "algo.gamma=1.5 is outside (0, 1): set a discount such as algo.gamma=0.99"),
        (["algo.gamma=1.0"], "algo.gamma=1.0 is outside (0, 1): set a discount such as algo.gamma=0.99"),
        (["algo=soft_vi", "algo.gamma=0"], "algo.gamma=0.0 is outside (0, 1): set a discount such as algo.gamma=0.99"),
        (SAC + ["algo.gamma=-0.1"], "algo.gamma=-0.1 is outside (0, 1): set a discount such as algo.gamma=0.99"),
        (
            SAC + ["algo.batch_size=0"],
            "algo.batch_size=0 must be > 0: set a positive number of transitions per update "
            "such as algo.batch_size=256",
        ),
        (
            ["algo.alpha=nan"],
            "algo.alpha=nan is not a finite number: set a positive entropy temperature such as algo.alpha=0.1",
        ),
        (["algo.alpha=-1"], "algo.alpha=-1.0 must be > 0: set a positive entropy temperature such as algo.alpha=0.1"),
        (
            SAC + ["algo.alpha=0"],
            "algo.alpha=0.0 must be > 0: set a positive entropy temperature such as algo.alpha=0.2",
        ),
        (
            ["env.rainy_probability=1.5"],
            "env.rainy_probability=1.5 is outside [0, 1]: set a probability that a move goes "
            "where it was meant such as env.rainy_probability=1.0",
        ),
        (["seed=-1"], "seed=-1 must be >= 0: set a seed such as seed=0"),
    ],
)
def test_out_of_range_values_name_key_value_and_fix(overrides, message):
    assert refused(overrides) == message


@pytest.mark.parametrize(
    "overrides, message",
    [
        (
            ["env.wall_penalty=inf"],
            "env.wall_penalty=inf is not a finite number: give it a finite value, e.g. "
            "env.wall_penalty=-100.0 (the default)",
        ),
        (
            ["env.subrewards.walls.wall=nan"],
            "env.subrewards.walls.wall=nan is not a finite number: give it a finite value "
            "(its comment: `python train.py --help`)",
        ),
        (
            DRUM + ["env.reward_weights.hit=inf"],
            "env.reward_weights.hit=inf is not a finite number: give it a finite "
            "value, e.g. env.reward_weights.hit=10.0 (the default)",
        ),
        (
            DRUM + ["env.miss_penalty=-inf"],
            "env.miss_penalty=-inf is not a finite number: give it a finite value, e.g. "
            "env.miss_penalty=1.0 (the default)",
        ),
    ],
)
def test_non_finite_weights_and_penalties_are_refused(overrides, message):
    assert refused(overrides) == message


def test_devices():
    assert refused(["device=gpu"]) == (
        "device=gpu is not a device: choose cpu, cuda, cuda:N or auto (e.g. device=cuda for a GPU)"
    )
    for ok in ("cpu", "auto"):
        validate_config(compose_config([f"device={ok}"]))
    import torch

    if torch.cuda.is_available():
        validate_config(compose_config(["device=cuda"]))
        n = torch.cuda.device_count()
        assert refused([f"device=cuda:{n}"]).startswith(f"device=cuda:{n}: this machine has {n} CUDA device(s)")
    else:
        for d in ("cuda", "cuda:0"):
            assert refused([f"device={d}"]).startswith(f"device={d}: CUDA is not available here")
            assert refused([f"device={d}"]).endswith("set device=cpu (or device=auto: CUDA where there is one)")


def test_a_budget_that_allows_no_update_is_refused_with_both_numbers():
    assert refused(SAC + ["algo.frames=5000"]) == (
        "algo.frames=5000 <= algo.init_random_frames=5000: every frame of the run would be a uniformly random action "
        "and no update would train the policy; raise algo.frames above 5000 or lower algo.init_random_frames "
        "(e.g. algo.init_random_frames=500)"
    )
    assert "algo.frames=100 <= algo.init_random_frames=400" in refused(
        ["experiment=taxi_blend_neural", "algo.frames=100", "algo.init_random_frames=400"]
    )
    validate_config(compose_config(SAC + ["algo.frames=5001"]))
    # demonstration pre-training updates the policy before the first frame: such a run has updates
    validate_config(compose_config(DRUM + ["algo.frames=100", "algo.init_random_frames=100"]))


def test_a_list_of_tabular_subpolicies_is_refused():
    assert refused(["shaping.subpolicies=[a,b]"]) == (
        "shaping.subpolicies=[a, b]: a tabular run reuses the sub-policies of ONE run folder (its subpolicies.pt "
        "holds all of them): set shaping.subpolicies_from=<run folder>, e.g. "
        "shaping.subpolicies_from=outputs/taxi_blend/taxi/seed0_<t>"
    )


@pytest.mark.parametrize(
    "overrides, message",
    [
        # a folder where a list of sub-policy runs goes: one line naming the key for "reuse another blend run"
        (
            ["shaping.subpolicies=outputs/s0"],
            "shaping.subpolicies=outputs/s0: lists sub-policy run folders ([a, b]); to reuse the sub-policies of "
            "another blend run (a taxi_blend run, a neural blend run or a stage-1 sweep folder) use "
            "shaping.subpolicies_from=outputs/s0",
        ),
        (
            [*SAC, "shaping=value", "shaping.subpolicies=outputs/stage1"],
            "shaping.subpolicies=outputs/stage1: lists sub-policy run folders ([a, b]); to reuse",
        ),
        # a list where one blend run folder goes: the key for a list
        (
            [*SAC, "shaping=value", "shaping.subpolicies_from=[a,b]"],
            "shaping.subpolicies_from=[a, b]: names ONE blend run folder; to list sub-policy runs: "
            "shaping.subpolicies=[a, b]",
        ),
        (
            ["shaping.subpolicies_from=[a,b]"],
            "shaping.subpolicies_from=[a, b]: names ONE blend run folder; a tabular run reuses the sub-policies of "
            "ONE run folder (its subpolicies.pt holds all of them): set shaping.subpolicies_from=<run folder>",
        ),
        # the key the runner does not read
        (
            [*SAC, "shaping=value", "shaping.subpolicies_from=outputs/s0"],
            "shaping.subpolicies_from=outputs/s0: reuses another blend run's sub-policies, which only the blend "
            "experiments do; a single neural run lists its sub-policies' run folders: "
            "shaping.subpolicies=[outputs/s0/subpolicies/<name>,...]",
        ),
        (
            ["experiment=taxi_blend_neural", "shaping.subpolicies=[a,b]"],
            "shaping.subpolicies=[a, b]: a blend experiment trains its own sub-policies or reuses another blend run's "
            "(or a stage-1 folder's): set shaping.subpolicies_from=<folder> (null: train)",
        ),
    ],
)
def test_subpolicies_of_the_wrong_kind_name_the_key_to_use(overrides, message):
    assert refused(overrides).startswith(message)


def test_subpolicies_of_the_right_kind_pass():
    validate_config(compose_config(["shaping.subpolicies_from=outputs/taxi_run"]))
    validate_config(compose_config([*SAC, "shaping=value", "shaping.subpolicies=[a,b]"]))
    validate_config(compose_config(["experiment=pusher_blend", "shaping.subpolicies_from=outputs/stage1"]))


@pytest.mark.parametrize(
    "overrides, message",
    [
        (
            [*SAC, "env=pusher", "shaping=gpi_init"],
            "shaping.subpolicies must list the sub-policies' run folders for a neural run, e.g. "
            "shaping.subpolicies=[outputs/reach_run,outputs/push_run]",
        ),
        (
            [*SAC, "env=pusher", "shaping=value", "shaping.subpolicies=[a,b]", "shaping.weights=[1.0,2.0,3.0]"],
            "shaping.weights=[1.0, 2.0, 3.0] has 3 entries for 2 sub-policies: give one per sub-policy, in "
            "env.subrewards order",
        ),
        (
            ["experiment=pusher_blend", "shaping.modes=[value]", "shaping.weights=[0.5]"],
            "shaping.weights=[0.5] has 1 entries for 2 sub-policies: give one per sub-policy",
        ),
    ],
)
def test_subpolicy_counts_are_checked_before_any_work(overrides, message):
    """A mode without the sub-policies it needs, and weights that do not match them: refused by validate_config."""
    assert refused(overrides).startswith(message)


def test_matching_weights_pass():
    validate_config(compose_config([*SAC, "shaping=value", "shaping.subpolicies=[a,b]", "shaping.weights=[0.5,1]"]))
    validate_config(compose_config(["experiment=pusher_blend", "shaping.modes=[value]", "shaping.weights=[0.5,1]"]))


def test_drum_skills_must_be_a_torch_file(tmp_path):
    missing = tmp_path / "none.pt"
    assert refused(DRUM + [f"env.skills={missing}"]) == (
        f"env.skills={missing}: stroke skills file {missing} does not exist; make it with `python -m "
        "blend_rl.drum.fit_skills --demos data/drum/demos.npz --out data/drum/skills.pt` (or set "
        "env.skills=data/drum/skills.pt, the shipped one)"
    )
    text = tmp_path / "skills.pt"
    text.write_text("not a torch file")
    assert refused(DRUM + [f"env.skills={text}"]).startswith(
        f"env.skills={text}: {text} is not a torch file (torch.save archive) of stroke skills; remake it with"
    )


def test_appended_unknown_keys_are_refused_naming_the_schema():
    assert refused(["+algo.alfa=0.5"]) == (
        "algo.alfa=0.5 is not a key of the algo schema TabularSoftQConfig (blend_rl/config.py): did you mean "
        "algo.alpha? its keys are name, alpha, gamma, steps, subpolicy_steps, lr, lr_schedule, lr_power, lr_min, "
        "explore_temperature, eval_every, subpolicy_start (`python train.py --help` documents each)"
    )
    # a Taxi run names the Taxi (tabular) root schema and its keys, not the drum one
    assert refused(["+foo=1"]) == (
        "foo=1 is not a key of the top-level schema of a tabular run (Config, blend_rl/config.py): its keys are env, "
        "algo, shaping, logger, runner, seed, device, threads, progress, overwrite (`python train.py --help` "
        "documents each)"
    )
    assert "top-level schema of a drum run (DrumRootConfig, blend_rl/drum/config.py)" in refused(DRUM + ["+sed=1"])
    assert refused(SAC + ["+env.foo=1"]).startswith(
        "env.foo=1 is not a key of the env schema GymEnvConfig (blend_rl/neural/config.py)"
    )
    # keys of a mapping (a sub-reward split) may still be added
    validate_config(
        compose_config(
            [
                "~env.subrewards.task",
                "+env.subrewards.deliver={move: 1.0, dropoff: 1.0}",
                "+env.subrewards.legal={illegal: 1.0}",
            ]
        )
    )


def test_typos_rejected_by_hydra_get_the_same_wording():
    from hydra.errors import HydraException

    from blend_rl.cli import composition_message

    def message(overrides):
        with pytest.raises(HydraException) as err:
            compose_config(overrides)
        return composition_message(err.value, overrides, "config")

    assert message(["sed=1"]).startswith(
        "sed=1 is not a key of the top-level schema of a tabular run (Config, blend_rl/config.py): did you mean seed?"
    )
    assert message(DRUM + ["sed=1"]).startswith("sed=1 is not a key of the top-level schema of a drum run")
    # an experiment that extends another (drum_blend: drum_sac, whose env is the drum kit) is a drum run too
    assert message(["experiment=drum_blend", "sed=1"]).startswith(
        "sed=1 is not a key of the top-level schema of a drum run (DrumRootConfig"
    )
    assert message(["algo.alpha=abc"]) == (
        "algo.alpha=abc: Value 'abc' of type 'str' could not be converted to Float; give a number (key of the algo "
        "schema TabularSoftQConfig (blend_rl/config.py)), e.g. algo.alpha=0.1"
    )
    assert message(["algo=foo"]) == (
        "Could not find 'algo/foo': algo=foo is not an option of group algo; choose one "
        "of sac, soft_q, soft_vi, tabular_soft_q, trajopt (conf/algo/)"
    )


@pytest.mark.parametrize("experiment", sorted(p.stem for p in (REPO / "conf" / "experiment").glob("*.yaml")))
def test_every_shipped_experiment_passes(experiment):
    validate_config(compose_config([f"experiment={experiment}"]))


def test_run_refuses_before_creating_anything(tmp_path):
    from blend_rl.run import run

    with pytest.raises(BlendError, match=r"algo.gamma=1.5 is outside \(0, 1\)"):
        run(compose_config(["algo.gamma=1.5"]), run_dir=tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
@pytest.mark.parametrize(
    "overrides, line",
    [
        (["algo.gamma=1.5"], "error: algo.gamma=1.5 is outside (0, 1): set a discount such as algo.gamma=0.99"),
        (["+algo.alfa=0.5"], "error: algo.alfa=0.5 is not a key of the algo schema TabularSoftQConfig"),
        (["algo.alfa=0.5"], "error: algo.alfa=0.5 is not a key of the algo schema TabularSoftQConfig"),
        (["algo.alpha=abc"], "error: algo.alpha=abc: Value 'abc' of type 'str' could not be converted to Float"),
        (SAC + ["algo.frames=5000"], "error: algo.frames=5000 <= algo.init_random_frames=5000"),
        (["device=gpu"], "error: device=gpu is not a device"),
    ],
)
def test_train_py_prints_one_line_exits_2_and_creates_no_folder(tmp_path, overrides, line):
    out = subprocess.run(
        [sys.executable, "train.py", *overrides, f"hydra.run.dir={tmp_path / 'run'}"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2, out.stderr
    assert out.stderr.startswith(line) and out.stderr.count("\n") == 1, out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_a_bad_value_in_a_sweep_is_refused_before_the_sweep_folder(tmp_path):
    out = subprocess.run(
        [sys.executable, "train.py", "-m", "algo.gamma=0.9,1.5", f"hydra.sweep.dir={tmp_path / 's'}"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().splitlines()[-1] == (
        "error: job #1 of the sweep (algo.gamma=1.5): algo.gamma=1.5 is outside (0, 1): set a discount such as "
        "algo.gamma=0.99"
    )
    assert not (tmp_path / "s").exists()
