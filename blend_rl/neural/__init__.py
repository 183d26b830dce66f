"""Neural (deep) maximum-entropy RL: SAC and neural soft Q-learning behind one off-policy TorchRL loop.

Modules, in the order a run uses them:

* :mod:`~blend_rl.neural.config`      structured-config schemas of the groups ``algo=sac|soft_q``, the gym and
  one-hot Taxi envs, ``collector=`` and ``checkpoint=``, plus the top-level ``resume`` key;
* :mod:`~blend_rl.neural.envs`        ``make_env(cfg)``: gymnasium envs through TorchRL with reward terms, the
  sub-reward override, and the shaping seam ``make_shaping(cfg)``;
* :mod:`~blend_rl.neural.networks`    MLP actor (TanhNormal) and Q-networks;
* :mod:`~blend_rl.neural.losses`      ``SoftQLoss`` (discrete actions), and ``make_algorithm(cfg, env)``, which
  wraps it or TorchRL's ``SACLoss`` with its optimisers and target-network updater;
* :mod:`~blend_rl.neural.loop`        the one off-policy loop and ``TrainingState``;
  its parts: :mod:`~blend_rl.neural.collectors` (the TorchRL collectors), :mod:`~blend_rl.neural.replay`
  (replay buffer, lean sampling), :mod:`~blend_rl.neural.updates` (one gradient update, loss means),
  :mod:`~blend_rl.neural.episodes` (evaluation episodes, training-episode returns);
* :mod:`~blend_rl.neural.checkpoint`  atomic training checkpoints, resume;
* :mod:`~blend_rl.neural.saved_policy` ``policy.pt``, ``load_policy(run_dir)`` -> ``LoadedPolicy`` (with
  ``soft_value(n_samples)`` and ``actor_parts``);
* :mod:`~blend_rl.neural.demo_replay` demonstrations replayed through the training env, behaviour cloning.

* :mod:`~blend_rl.neural.task`        the task interface: how an application (the drum kit) plugs into the loop,
  looked up by ``env.kind``.

Only :mod:`~blend_rl.neural.task` (pure Python) is imported by ``import blend_rl``: the tabular experiments never pay
for TorchRL's import time.
"""

from importlib import import_module

# The public names, imported on first use (so the line above stays true).
_PUBLIC = {
    "load_policy": "blend_rl.neural.saved_policy",
    "LoadedPolicy": "blend_rl.neural.saved_policy",
    "make_env": "blend_rl.neural.envs",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name):
    if name in _PUBLIC:
        return getattr(import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'blend_rl.neural' has no attribute {name!r}")
