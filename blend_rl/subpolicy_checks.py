"""Checks of a run's sub-policy options that need no work: which key names them, and how many there are.

``shaping.subpolicies`` (a list of sub-policy run folders) against ``shaping.subpolicies_from`` (one blend run
whose sub-policies to reuse), a neural mode that needs sub-policies without any, and ``shaping.weights`` with the
wrong number of entries. Called by :func:`blend_rl.validate.validate_config` before the run folder exists; no torch.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, ListConfig

from blend_rl.config_values import raw as _raw
from blend_rl.config_values import show as _show
from blend_rl.errors import BlendError

#: Runner names of ``runner`` (blend_rl.run dispatches on them) and what kind of run each is.
TABULAR_RUNNERS = ("taxi_blend",)
NEURAL_RUNNERS = ("neural", "neural_blend")


def check_subpolicies(cfg: Any) -> None:
    """``shaping.subpolicies`` (sub-policy run folders) vs ``shaping.subpolicies_from`` (one blend run to reuse)."""
    shaping, runner = cfg.get("shaping"), str(cfg.get("runner"))
    if not isinstance(shaping, DictConfig):
        return
    subs, source = _raw(shaping, "subpolicies"), _raw(shaping, "subpolicies_from")
    one = "set shaping.subpolicies_from=<run folder>, e.g. shaping.subpolicies_from=outputs/taxi_blend/taxi/seed0_<t>"
    tabular = f"a tabular run reuses the sub-policies of ONE run folder (its subpolicies.pt holds all of them): {one}"
    blend = "a blend experiment trains its own sub-policies or reuses another blend run's (or a stage-1 folder's)"
    if source is not None and not isinstance(source, str):
        fix = tabular if runner in TABULAR_RUNNERS else f"to list sub-policy runs: shaping.subpolicies={_show(source)}"
        raise BlendError(f"shaping.subpolicies_from={_show(source)}: names ONE blend run folder; {fix}")
    if subs is not None and not isinstance(subs, (list, ListConfig)):
        raise BlendError(
            f"shaping.subpolicies={_show(subs)}: lists sub-policy run folders ([a, b]); to reuse the sub-policies of "
            f"another blend run (a taxi_blend run, a neural blend run or a stage-1 sweep folder) use "
            f"shaping.subpolicies_from={_show(subs)}"
        )
    if subs is not None and runner in (*TABULAR_RUNNERS, "neural_blend"):
        why = tabular if runner in TABULAR_RUNNERS else f"{blend}: set shaping.subpolicies_from=<folder> (null: train)"
        raise BlendError(f"shaping.subpolicies={_show(subs)}: {why}")
    if source is not None and runner == "neural":
        raise BlendError(
            f"shaping.subpolicies_from={source}: reuses another blend run's sub-policies, which only the blend "
            f"experiments do; a single neural run lists its sub-policies' run folders: "
            f"shaping.subpolicies=[{source}/subpolicies/<name>,...]"
        )


def check_subpolicy_counts(cfg: Any) -> None:
    """Neural runs: a mode that needs sub-policies names them, and ``shaping.weights`` has one per sub-policy
    (``shaping.subpolicies`` of a single run, ``env.subrewards`` of a blend run): refused before any work."""
    from blend_rl.shaping.modes import REGISTRY, SUBPOLICIES_NEEDED, needs, weights_count_message

    shaping, runner = cfg.get("shaping"), str(cfg.get("runner"))
    if not isinstance(shaping, DictConfig) or runner not in NEURAL_RUNNERS:
        return
    if _raw(cfg, "resume"):
        return  # a resumed run continues with its saved config; what differs from it is refused by the resume rule
    modes = _raw(shaping, "modes")
    modes = [str(m) for m in modes] if isinstance(modes, (list, ListConfig)) else []
    subs = _raw(shaping, "subpolicies")
    listed = list(subs) if isinstance(subs, (list, ListConfig)) else None
    one = len(modes) == 1  # a neural run trains one learner: several modes are refused by the shaping factory
    if runner == "neural" and one and not listed and modes[0] in REGISTRY and needs(modes[0], "subpolicies"):
        raise BlendError(SUBPOLICIES_NEEDED)
    weights = _raw(shaping, "weights")
    if not isinstance(weights, (list, ListConfig)):
        return  # null (all 1) or a wrong type, which check_weights names
    env = cfg.get("env")
    subrewards = _raw(env, "subrewards") if isinstance(env, DictConfig) else None
    n = len(listed) if runner == "neural" and listed else None
    if runner != "neural" and isinstance(subrewards, (dict, DictConfig)) and len(subrewards):
        n = len(subrewards)
    wrong = weights_count_message(list(weights), n) if n is not None else None
    if wrong:
        raise BlendError(wrong)
