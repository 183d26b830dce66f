"""blend_rl: blending maximum-entropy subskills through potential-based reward shaping (PyTorch / TorchRL / Hydra).

Importing the package registers ``blend_rl/DrumKit-v0`` with gymnasium, so any RL library can build it::

    import gymnasium as gym
    import blend_rl  # noqa: F401  (registers blend_rl/DrumKit-v0)
    env = gym.make("blend_rl/DrumKit-v0", dof=4, score=[[0.0, "snare", 100], [0.5, "tom", 90]])

The registration is by entry-point string: ``import blend_rl`` imports gymnasium (and numpy) but neither torch nor
MuJoCo; those load when ``gym.make`` builds the env. The drum kit's task of the neural loop (``env.kind=drumkit``,
:mod:`blend_rl.neural.task`) is registered the same way. The env's options are listed on
:class:`blend_rl.envs.drumkit.env.DrumKitEnv`.
"""

from blend_rl.envs import register_envs as _register_envs
from blend_rl.neural.task import register_task as _register_task

_register_envs()
# The applications' tasks of the neural loop, by entry-point string (blend_rl.neural.task): imported on first use.
_register_task("drumkit", "blend_rl.drum.task:TASK")
