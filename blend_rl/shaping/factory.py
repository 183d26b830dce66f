"""Build the neural shaping transform from config: sub-policy run folders -> frozen soft values -> ValueShaping.

Used by the neural loop's seam :func:`blend_rl.neural.envs.make_shaping`. Config (``conf/shaping/*.yaml``):

* ``shaping.modes``: exactly one of ``none``, ``value``, ``value_corrected``, ``log_policy`` for a neural run;
* ``shaping.subpolicies``: the run folders of the sub-policies (each a finished ``experiment=sac_gym`` run,
  typically with ``env.subreward=<name>``);
* ``shaping.zero_reward``: for ``value_corrected``, a run trained on the zero reward (all weights 0) on the same env;
* ``shaping.where``: ``env`` (shape in the env, collector side) or ``replay`` (store raw rewards, shape on sample);
* ``shaping.n_samples``: action samples per state in a SAC sub-policy's soft value (4: the shaped loop is ~10 %
  slower than the unshaped one in bench/sac_throughput.py, 16: ~32 %).
"""

from __future__ import annotations

from omegaconf import ListConfig

from blend_rl.shaping.transform import SHAPING_MODES, DiscreteSoftQValue, SACSoftValue, ValueShaping

WHERE = ("env", "replay")


class _LoadedSACValue(SACSoftValue):
    """A SAC sub-policy's soft value, with the loaded policy's own (clamped, bounded) log-probability."""

    def __init__(self, policy, n_samples: int):
        super().__init__(policy._dist, policy.q, policy.alpha, n_samples, policy.signature["action_dim"])
        self._policy = policy

    def log_prob(self, obs, action):
        return self._policy.log_prob(obs, action)


def soft_value_of(policy, n_samples: int):
    """Wrap a :class:`~blend_rl.neural.checkpoint.LoadedPolicy` as a :class:`~blend_rl.shaping.transform.SoftValue`."""
    if policy.discrete:
        return DiscreteSoftQValue(policy.q_all, policy.alpha)
    return _LoadedSACValue(policy, n_samples)


def make_value_shaping(cfg, *, env_signature: dict | None, device: str = "cpu"):
    """``(train-env transforms, replay-buffer transform)`` for ``cfg.shaping``; ``(None, None)`` for ``none``."""
    from blend_rl.neural.checkpoint import load_policy

    sh = cfg.get("shaping")
    modes = list(sh.modes) if sh is not None and sh.get("modes") is not None else ["none"]
    if modes == ["none"]:
        return None, None
    if len(modes) != 1:
        raise ValueError(f"shaping.modes={modes}: a neural run trains one learner; pick one mode (e.g. shaping=value) "
                         "and sweep modes with -m shaping=none,value,value_corrected,log_policy")
    mode = modes[0]
    if mode not in SHAPING_MODES:
        raise ValueError(f"shaping mode {mode!r} is not available for neural runs yet; use one of "
                         f"{['none', *SHAPING_MODES]}")
    runs = sh.get("subpolicies")
    if runs is None or isinstance(runs, str) or not isinstance(runs, (list, tuple, ListConfig)) or not runs:
        raise ValueError("shaping.subpolicies must list the sub-policies' run folders for a neural run, e.g. "
                         "shaping.subpolicies=[outputs/reach_run,outputs/push_run] (produce each with "
                         "`python train.py experiment=sac_gym env=<env> env.subreward=<name>`)")
    where = sh.get("where", "env")
    if where not in WHERE:
        raise ValueError(f"shaping.where={where!r}; choose one of {list(WHERE)}")
    k = int(sh.get("n_samples", 4))
    values = [soft_value_of(load_policy(r, device, signature=env_signature), k) for r in runs]
    zero = None
    if mode == "value_corrected":
        if sh.get("zero_reward") is None:
            raise ValueError("shaping=value_corrected needs shaping.zero_reward: the run folder of a policy trained on "
                             "the zero reward on this env (`python train.py experiment=sac_gym env=<env> "
                             "env.subreward=zero`)")
        zero = soft_value_of(load_policy(sh.zero_reward, device, signature=env_signature), k)
    transform = ValueShaping(values, gamma=float(cfg.algo.gamma), mode=mode, zero_value=zero)
    return ([transform], None) if where == "env" else (None, transform)
