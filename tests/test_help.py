"""``--help`` and start-up: the groups an entry point accepts, each key's comment from conf/, and no heavy import
(torch, torchrl, mujoco, matplotlib, tensorboard) before the config is composed and validated."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from blend_rl.cli import help_text

REPO = Path(__file__).resolve().parents[1]
# gymnasium is not among them: `import blend_rl` registers blend_rl/DrumKit-v0 with it (~0.2 s; gymnasium 1.x has
# no plugin entry points to do that lazily)
HEAVY = ("torch", "torchrl", "tensordict", "mujoco", "matplotlib", "tensorboard")
EXPERIMENTS = sorted(p.stem for p in (REPO / "conf" / "experiment").glob("*.yaml"))


def key_rows(text: str) -> dict[str, str]:
    """``{key=value: comment}`` of the Keys section of a help page."""
    rows = {}
    for line in text.split("== Keys ==", 1)[1].splitlines()[1:]:
        m = re.match(r"^  (\S.*?)(?:\s{2,}# (.*))?$", line)
        if m:
            rows[m.group(1)] = m.group(2) or ""
    return rows


def test_train_help_lists_the_groups_it_accepts_and_no_schema():
    text = help_text("config", [], prog="train.py")
    assert "schema" not in text
    groups = re.findall(r"^  (\w+)\s{2,}(.*)$", text.split("== Groups ==", 1)[1].split("== Keys ==")[0], re.M)
    assert [g for g, _ in groups] == ["algo", "checkpoint", "collector", "env", "experiment", "logger", "shaping"]
    options = dict(groups)
    assert options["algo"].startswith("sac, soft_q, soft_vi, *tabular_soft_q, trajopt  # learner for sub-policies")
    assert "*taxi_blend" in options["experiment"]


def test_train_help_shows_each_keys_comment_for_the_selected_config():
    rows = key_rows(help_text("config", [], prog="train.py"))
    assert rows["algo.gamma=0.99"] == "discount factor (also used in the potential difference)"
    assert rows["env.wall_penalty=-100.0"].startswith("reward added when a move leaves the taxi where it was")
    assert rows["seed=0"] == "master seed: same seed + same config = identical curves"
    assert not any(k.startswith(("resume=", "score=", "collector")) for k in rows)  # not keys of a Taxi run
    drum = key_rows(help_text("config", ["experiment=drum_sac", "algo.alpha=0.02"], prog="train.py"))
    # the experiment's own comment, beside the value the command line gives
    assert drum["env.control_hz=50.0"].startswith("20 ms decisions")
    assert drum["algo.alpha=0.02"].startswith("fixed temperature: on this reward scale")
    # a key the experiment leaves to its schema: the comment on the schema's field (blend_rl/neural/config.py)
    assert drum["algo.frames=100000"] == "env frames (steps) of the whole run: the x-axis of every curve"
    assert drum["env.reward_weights={promp: 0.001, vaj: 0.001, hit: 1..."].startswith("log-densities span")
    assert "collector.frames_per_batch=50" in drum


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_key_of_every_experiment_has_its_comment(experiment):
    rows = key_rows(help_text("config", [f"experiment={experiment}"], prog="train.py"))
    assert rows and [k for k, c in rows.items() if not c] == []


def test_evaluate_help_shows_its_own_keys():
    text = help_text("evaluate", [], prog="evaluate.py")
    assert "== Groups ==" not in text and "schema" not in text  # evaluate composes no group
    rows = key_rows(text)
    assert list(rows) == [
        "run=null",
        "policy=final",
        "score=null",
        "drop_unknown=null",
        "episodes=10",
        "out=null",
        "video=false",
        "video_fps=25",
        "video_width=480",
        "video_height=360",
        "camera=player",
        "audio_rate=22050",
        "window_s=0.05",
        "seed=0",
        "threads=1",
        "progress=true",
    ]
    assert rows["window_s=0.05"].startswith("drumming: onset matching window")


def imported(args: list[str]) -> tuple[subprocess.CompletedProcess, set[str]]:
    """Run ``python -X importtime <args>`` and return the process and the top-level packages it imported."""
    out = subprocess.run([sys.executable, "-X", "importtime", *args], cwd=REPO, capture_output=True, text=True)
    modules = {
        m.group(1).split(".")[0] for m in re.finditer(r"^import time:\s+\d+ \|\s+\d+ \|\s+(\S+)", out.stderr, re.M)
    }
    return out, modules


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, code",
    [
        (["train.py", "--help"], 0),
        (["train.py", "experiment=drum_sac", "--help"], 0),
        (["evaluate.py", "--help"], 0),
        (["train.py", "algo.alfa=0.5"], 2),  # a typo
        (["train.py", "+algo.alfa=0.5"], 2),  # an appended unknown key
        (["train.py", "algo.alpha=abc"], 2),  # a wrong type
        (["train.py", "algo.gamma=1.5"], 2),  # out of range
        (["train.py", "experiment=sac_gym", "algo.frames=10"], 2),  # a budget that allows no update
        (["train.py", "device=cuda"], 2),  # no CUDA in this torch (CPU wheel); skipped where there is
    ],
)
def test_help_and_rejected_overrides_import_nothing_heavy(tmp_path, args, code):
    if "device=cuda" in args:
        import torch

        if torch.version.cuda is not None:
            pytest.skip("this torch is built with CUDA: asking it whether a GPU is there needs torch")
    out, modules = imported(
        args[:1] + ([f"hydra.run.dir={tmp_path / 'run'}"] if args[0] == "train.py" else []) + args[1:]
    )
    assert out.returncode == code, out.stderr[-2000:]
    assert sorted(modules & set(HEAVY)) == []
    assert {"hydra", "omegaconf", "blend_rl"} <= modules  # the measurement sees imports at all
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_blend_error_and_the_validator_import_without_torch():
    code = (
        "import sys; from blend_rl.errors import BlendError; import blend_rl.validate, blend_rl.cli, "
        f"blend_rl.config; heavy = sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}); print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
    from blend_rl.errors import BlendError
    from blend_rl.run import BlendError as ReExported

    assert ReExported is BlendError
