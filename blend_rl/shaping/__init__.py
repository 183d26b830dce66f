"""Reward shaping from sub-policies: the public names, imported lazily (``import blend_rl.shaping`` stays light).

* :class:`ValueShaping` (TorchRL ``Transform``): ``value``, ``value_corrected``, ``log_policy``, ``advantage``;
* :class:`DiscreteSoftQValue`, :class:`SACSoftValue`: a sub-policy seen through its soft value and log-policy;
* :func:`soft_value_of`: ``policy.soft_value(n_samples)`` of a policy loaded with :func:`blend_rl.neural.load_policy`
  (kept for older callers; :meth:`LoadedPolicy.soft_value` is the public way);
* :class:`PotentialShaping`: the same potential as a plain ``gymnasium.Wrapper`` (Stable-Baselines3, CleanRL).
"""

from importlib import import_module

_PUBLIC = {
    "ValueShaping": "blend_rl.shaping.transform",
    "DiscreteSoftQValue": "blend_rl.shaping.transform",
    "SACSoftValue": "blend_rl.shaping.transform",
    "SoftValue": "blend_rl.shaping.transform",
    "soft_value_of": "blend_rl.shaping.factory",
    "PotentialShaping": "blend_rl.shaping.gym_wrapper",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name):
    if name in _PUBLIC:
        return getattr(import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'blend_rl.shaping' has no attribute {name!r}")
