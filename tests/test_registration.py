"""``import blend_rl`` registers ``blend_rl/DrumKit-v0`` with gymnasium, lazily (no torch, no MuJoCo at import)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env={**__import__("os").environ, "PYTHONPATH": str(REPO)},
    )


@pytest.mark.slow
def test_import_blend_rl_is_light_and_registers_by_entry_point_string():
    out = _python(
        "import json, sys\n"
        "import blend_rl\n"
        "import gymnasium as gym\n"
        "spec = gym.spec('blend_rl/DrumKit-v0')\n"
        "heavy = [m for m in ('torch', 'torchrl', 'tensordict', 'mujoco', 'matplotlib', 'tensorboard')"
        " if m in sys.modules]\n"
        "print(json.dumps({'entry_point': spec.entry_point, 'heavy': heavy}))\n"
    )
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got == {"entry_point": "blend_rl.envs.drumkit.env:DrumKitEnv", "heavy": []}


@pytest.mark.slow
def test_gym_make_after_import_blend_rl_alone():
    """What a user of any RL library writes: no ``import blend_rl.envs.drumkit``."""
    out = _python(
        "import blend_rl\n"
        "import gymnasium as gym\n"
        "env = gym.make('blend_rl/DrumKit-v0', dof=4, score=[[0.0, 'snare', 100], [0.5, 'tom', 90]])\n"
        "obs, info = env.reset(seed=0)\n"
        "obs, reward, terminated, truncated, info = env.step(env.action_space.sample())\n"
        "print(type(env.unwrapped).__name__, obs.shape == env.observation_space.shape, sorted(info['reward_terms']))\n"
        "env.close()\n"
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[-2] == "DrumKitEnv True ['hit', 'promp', 'vaj', 'wrong']"


def test_registration_is_idempotent_and_shared_with_the_drumkit_package():
    import gymnasium as gym

    import blend_rl.envs
    import blend_rl.envs.drumkit as drumkit

    before = gym.spec(drumkit.ENV_ID)
    blend_rl.envs.register_envs()
    assert drumkit.ENV_ID == blend_rl.envs.DRUMKIT_ID == "blend_rl/DrumKit-v0"
    assert gym.spec(drumkit.ENV_ID) is before  # registered once, not overridden


def test_env_class_documents_reward_and_score_options():
    from blend_rl.envs.drumkit.env import DrumKitConfig, DrumKitEnv

    doc = DrumKitEnv.__doc__
    options = (
        "reward_weights",
        "skills",
        "vaj_alpha",
        "vaj_source",
        "hit_tolerance_s",
        "hit_sigma_s",
        "velocity_sigma",
        "wrong_pad_penalty",
        "extra_hit_penalty",
        "miss_penalty",
        "score",
        "note_map",
        "drop_unknown",
        "min_gap_s",
        "random_duration_s",
        "random_bpm_range",
        "random_pads",
        "camera",
    )
    for name in options:
        assert name in DrumKitConfig.__dataclass_fields__, name
        assert f"``{name}``" in doc, f"{name} is not documented on DrumKitEnv"
