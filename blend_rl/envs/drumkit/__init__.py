"""Simulated robot drumming: WAM arm + drum kit (MuJoCo), scores, hit detection and the ``blend_rl/DrumKit-v0`` env.

``import blend_rl`` (and so importing this package) registers ``blend_rl/DrumKit-v0`` with gymnasium (the env
module itself, and with it MuJoCo, is only imported by ``gym.make`` or on first access of a re-exported name)::

    import gymnasium as gym
    import blend_rl  # noqa: F401  (registration)
    env = gym.make("blend_rl/DrumKit-v0", dof=4, score=[[0.0, "snare", 100], [0.5, "tom", 90]])

The options (reward terms and their weights, scores) are documented on :class:`~blend_rl.envs.drumkit.env.DrumKitEnv`.
"""

from __future__ import annotations

import importlib
from typing import Any

from blend_rl.envs import DRUMKIT_ID, register_envs

ENV_ID = DRUMKIT_ID
register_envs()  # done by ``import blend_rl`` already; kept for code that reloads this module alone

_EXPORTS = {
    "DrumKitEnv": "env",
    "DrumKitConfig": "config",
    "REWARD_TERMS": "config",
    "DEFAULT_REWARD_WEIGHTS": "config",
    "Hit": "hits",
    "HitDetector": "hits",
    "read_hits_csv": "hits",
    "write_hits_csv": "hits",
    "speed_to_velocity": "hits",
    "velocity_to_speed": "hits",
}

__all__ = ["ENV_ID", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
