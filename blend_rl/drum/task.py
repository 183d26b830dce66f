"""The drum kit as a task of the generic neural loop (``env.kind=drumkit``; :mod:`blend_rl.neural.task`).

:data:`TASK` is registered by ``blend_rl/__init__.py`` as ``"blend_rl.drum.task:TASK"``, so the loop finds it by
name and never imports this package itself. Its parts:

* the env: ``blend_rl/DrumKit-v0`` with the options of ``cfg.env`` (:func:`~blend_rl.drum.config.drumkit_options`;
  a relative ``skills`` path is looked up in the working directory, then the repository);
* the reward terms: the per-pad split of ``info["pad_reward_terms"]`` (``vaj`` and per pad ``promp_<pad>``,
  ``hit_<pad>``, ``wrong_<pad>``), what ``env.subrewards`` groups into one sub-reward per pad;
* the evaluator: :class:`~blend_rl.drum.policy.DrumEvaluator` (the fixed validation scores, ``eval/drum/*``);
* the demonstrations: the planner's (``algo.demos``, :mod:`blend_rl.drum.planner_demonstrations`);
* the summary: final / best validation F1 and the frames to each of :data:`F1_LEVELS`.
"""

from __future__ import annotations

from typing import Any

from blend_rl.drum.config import drumkit_options
from blend_rl.neural.task import Demonstrations, Task
from blend_rl.paths import resolve_path

__all__ = ["F1_LEVELS", "TASK", "drum_summary", "pad_terms"]

#: F1 levels whose first crossing (frames) a drumming run reports: ``frames_to_f1_<level>``.
F1_LEVELS = (0.5, 0.9, 0.95)


def make_env(env_cfg: Any, options: Any = None):
    """The TorchRL ``GymEnv`` of ``cfg.env`` (observations are float32 already: no transforms follow it)."""
    from torchrl.envs import GymEnv

    import blend_rl.envs.drumkit as drumkit  # registers blend_rl/DrumKit-v0

    options = {**drumkit_options(env_cfg), **dict(options or {})}
    if options.get("skills") is not None:
        options["skills"] = str(resolve_path(options["skills"]))
    return GymEnv(drumkit.ENV_ID, **options), []


def pad_terms(env_cfg: Any) -> tuple[str, ...]:
    """The drum kit's per-pad reward terms (``info["pad_reward_terms"]`` of DrumKit-v0) for ``cfg.env``'s kit."""
    from blend_rl.envs.drumkit.wam import KitSpec

    options = drumkit_options(env_cfg)
    kit = options["kit"]
    spec = KitSpec(dof=int(options["dof"])) if kit is None else KitSpec(**kit)
    return ("vaj", *(f"{term}_{pad}" for pad in spec.pad_names for term in ("promp", "hit", "wrong")))


def make_evaluator(cfg: Any):
    """The validation of a drumming policy during training (:class:`~blend_rl.drum.policy.DrumEvaluator`)."""
    from blend_rl.drum.policy import DrumEvaluator

    return DrumEvaluator(
        drumkit_options(cfg.env),
        int(cfg.algo.eval_episodes),
        video_s=float(cfg.env.eval_video_s),
        window_s=float(cfg.env.eval_window_s),
        device=cfg.device,
    )


def demonstrations(cfg: Any) -> Demonstrations:
    """The planner demonstrations of ``algo.demos``, refused (ValueError) when made for other env settings."""
    from blend_rl.drum.planner_demonstrations import DemoError, load_demos

    try:
        demos = load_demos(cfg.algo.demos, drumkit_options(cfg.env))
    except DemoError as exc:
        raise ValueError(str(exc)) from exc
    pads = demos["meta"]["pads"]
    episodes = [
        ({"score": [[float(t), pads[int(p)], int(v)] for t, p, v in score]}, actions)
        for score, actions in zip(demos["scores"], demos["actions"], strict=True)
    ]
    return Demonstrations(
        episodes,
        source=str(demos["path"]),
        remake=f"python -m blend_rl.drum.planner_demonstrations --out {cfg.algo.demos}",
    )


def drum_summary(evals: list[dict]) -> dict:
    """Final / best validation F1 and timing, and the frames at which F1 first reached each of :data:`F1_LEVELS`."""
    scored = [e for e in evals if e.get("f1") is not None]
    if not scored:
        return {}
    last = scored[-1]
    out = {
        "final_f1": last["f1"],
        "best_f1": max(e["f1"] for e in scored),
        "final_timing_mean_abs_ms": last.get("timing_mean_abs_ms"),
        "final_velocity_error": last.get("velocity_error"),
    }
    for level in F1_LEVELS:
        out[f"frames_to_f1_{level:g}"] = next((int(e["frames"]) for e in scored if e["f1"] >= level), None)
    return out


TASK = Task(
    "drumkit",
    make_env=make_env,
    reward_terms=pad_terms,
    terms_key="pad_reward_terms",
    make_evaluator=make_evaluator,
    demonstrations=demonstrations,
    summary=drum_summary,
)
