"""blend_rl: blending maximum-entropy subskills through potential-based reward shaping (PyTorch / TorchRL / Hydra).

Importing the package registers ``blend_rl/DrumKit-v0`` with gymnasium, so any RL library can build it::

    import gymnasium as gym
    import blend_rl  # noqa: F401  (registers blend_rl/DrumKit-v0)
    env = gym.make("blend_rl/DrumKit-v0", dof=4, score=[[0.0, "snare", 100], [0.5, "tom", 90]])

The registration is by entry-point string: ``import blend_rl`` imports gymnasium (and numpy) but neither torch nor
MuJoCo; those load when ``gym.make`` builds the env. The env's options are listed on
:class:`blend_rl.envs.drumkit.env.DrumKitEnv`.
"""

from blend_rl.envs import register_envs as _register_envs

_register_envs()
