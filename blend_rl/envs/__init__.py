"""Environments: Taxi (tabular model + gymnasium wrapper) and the ``blend_rl/DrumKit-v0`` drum kit.

:func:`register_envs` (called by ``import blend_rl``) registers ``blend_rl/DrumKit-v0`` with gymnasium by its
entry-point *string*: the env module, and with it MuJoCo and the stroke skills (torch), is only imported when
``gym.make`` builds the env, so importing blend_rl stays light.
"""

from __future__ import annotations

DRUMKIT_ID = "blend_rl/DrumKit-v0"
DRUMKIT_ENTRY_POINT = "blend_rl.envs.drumkit.env:DrumKitEnv"

__all__ = ["DRUMKIT_ID", "DRUMKIT_ENTRY_POINT", "register_envs"]


def register_envs() -> None:
    """Register ``blend_rl/DrumKit-v0`` with gymnasium (idempotent)."""
    import gymnasium as gym

    if DRUMKIT_ID not in gym.registry:
        # No max_episode_steps: the env truncates itself at score end + tail (score lengths vary).
        gym.register(id=DRUMKIT_ID, entry_point=DRUMKIT_ENTRY_POINT)
