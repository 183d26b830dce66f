"""Robot drumming by trajectory optimisation (thesis Chapter 6): one Hydra job -> one run folder.

``python train.py experiment=drum_trajopt score=<file.mid>`` runs :func:`run_drum_trajopt`:

1. load the score for the kit (``env=drumkit``) and the stroke ProMPs (``env.skills``);
2. optimise the joint trajectory for the whole score, play it in MuJoCo and re-time it
   (:func:`blend_rl.drum.trajopt.optimise_score`);
3. write the run folder::

       <run>/.hydra/               the resolved config (Hydra)
       <run>/events.out.tfevents.* train/<term> per optimiser step (loss, objective, promp, vaj, torque, clearance,
                                   strike), train/timing/{f1,mean_abs_ms,max_abs_ms} per re-timing round,
                                   eval/<figure> of the final performance, hparams
       <run>/trajectory.npz        the played joint targets (blend_rl.drum.trajopt.save_trajectory)
       <run>/metrics.json          summary: evaluation figures, rounds, calibration, styles, elapsed time
       <run>/hits.csv, eval.json, timeline.png   the evaluation files of the training score (as evaluate.py)

``python evaluate.py run=<run> score=<file.mid> [video=true] [out=<dir>]`` runs :func:`evaluate_run`: it plays
the run's stored trajectory when ``score`` is the score it was made for (or is left out), and otherwise
re-optimises a trajectory for the new score with the run's own settings (``env`` and ``algo`` of its
``.hydra/config.yaml``) and saves it as ``eval_trajectory.npz`` next to the other files. It writes
``hits.csv``, ``eval.json``, ``timeline.png`` and, with ``video=true``, ``performance.mp4`` (rendered frames +
synthesized drum audio) into ``out`` (default: the run folder).
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from blend_rl.drum.config import drumkit_options
from blend_rl.drum.metrics import DEFAULT_WINDOW_S, evaluate_performance, summary_line
from blend_rl.drum.trajopt import (
    TRAIN_HINT,
    DrumSetup,
    Performance,
    TrajectoryError,
    TrajOptSettings,
    kit_dict,
    load_trajectory,
    optimise_score,
    play_targets,
    save_trajectory,
)
from blend_rl.envs.drumkit.hits import write_hits_csv
from blend_rl.envs.drumkit.score import Score
from blend_rl.logging import Logger
from blend_rl.run import BlendError

log = logging.getLogger(__name__)

__all__ = ["evaluate_run", "record_video", "run_drum_trajopt", "summary_table", "write_evaluation"]

#: Headline figures of eval.json logged as eval/<key> scalars and kept in metrics.json.
HEADLINE = ("f1", "precision", "recall", "timing_mean_abs_ms", "timing_median_abs_ms", "timing_p95_abs_ms",
            "timing_max_abs_ms", "timing_signed_mean_ms", "velocity_error", "wrong_pad", "extra", "missed")  # fmt: skip


def _progress(enabled: bool):
    def say(msg: str) -> None:
        if enabled:
            print(f"[drum] {msg}", file=sys.stderr, flush=True)

    return say


def _score_source(spec: Any) -> Any:
    if isinstance(spec, (str, Path)):
        return str(spec)
    return OmegaConf.to_container(spec, resolve=True) if OmegaConf.is_config(spec) else spec


def _load_score(setup: DrumSetup, spec: Any) -> Score:
    if OmegaConf.is_config(spec):
        spec = OmegaConf.to_container(spec, resolve=True)
    return setup.load_score(spec)


def write_evaluation(out_dir: Path, pads, score: Score, perf: Performance, *,
                     window_s: float = DEFAULT_WINDOW_S, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``hits.csv``, ``eval.json`` and ``timeline.png`` for one performance; returns the eval dict.

    ``pads``: the kit's pad names in kit order (``DrumSetup.pads``, ``DrumKitEnv.pad_names``)."""
    from blend_rl.drum.media import plot_timeline

    out_dir.mkdir(parents=True, exist_ok=True)
    ev = evaluate_performance(score, perf.hits, window_s=window_s, pads=pads)
    ev["env_reward_terms"] = perf.reward_terms
    ev["env_return"] = perf.episode_return
    ev["clipped_steps"] = perf.clipped_steps
    ev.update(extra or {})
    write_hits_csv(out_dir / "hits.csv", perf.hits)
    (out_dir / "eval.json").write_text(json.dumps(ev, indent=2) + "\n")
    plot_timeline(out_dir / "timeline.png", score, perf.hits, ev, pads=pads)
    return ev


def record_video(path: Path, setup: DrumSetup, score: Score, targets: np.ndarray, *, fps: int = 25,
                 rate: int = 22050) -> Performance:
    """Play ``targets`` in a rendering env, write ``path`` (MP4 with the synthesized hits), return the play."""
    from blend_rl.drum.media import FrameGrabber, synthesize_hits, write_video

    if setup.env.render_mode != "rgb_array":
        raise ValueError("record_video needs a DrumSetup built with render=True")
    grab = FrameGrabber(fps)
    perf = play_targets(setup, score, targets, on_step=grab)
    audio = synthesize_hits(perf.hits, len(grab.frames) / fps, rate=rate, offset_s=setup.count_in_s, pads=setup.pads)
    write_video(path, grab.frames, fps, audio, rate)
    return perf


def run_drum_trajopt(cfg: DictConfig, run_dir: str | Path) -> dict:
    """Run ``experiment=drum_trajopt`` into ``run_dir``; returns the ``metrics.json`` content."""
    run_dir = Path(run_dir)
    if cfg.get("score") is None:
        raise BlendError(f"no score given: run `{TRAIN_HINT}` (a .mid or .json file, or an inline "
                         "score=[[0.0,snare,90],[0.6,tom,90]])")  # fmt: skip
    say = _progress(bool(cfg.progress))
    t_start = time.perf_counter()
    setup = DrumSetup(drumkit_options(cfg.env))
    try:
        settings = TrajOptSettings.from_mapping(OmegaConf.to_container(cfg.algo, resolve=True))
        score = _load_score(setup, cfg.score)
        logger = Logger.from_config(run_dir, cfg.logger)
        say(f"score {score.name!r}: {len(score.notes)} notes over {score.duration_s:.2f} s; "
            f"{setup.n_steps(score)} control steps at {1 / setup.dt:g} Hz")  # fmt: skip
        result = optimise_score(setup, score, settings, logger=logger, progress=say)
        save_trajectory(run_dir / "trajectory.npz", setup, result, settings)
        ev = write_evaluation(run_dir, setup.pads, score, result.performance,
                              extra={"source": "trained", "trajectory": "trajectory.npz"})  # fmt: skip
    finally:
        setup.close()
    elapsed = time.perf_counter() - t_start
    for key in HEADLINE:
        if ev[key] is not None:
            logger.scalar(f"eval/{key}", ev[key], 0)
    for term, value in result.performance.reward_terms.items():
        logger.scalar(f"eval/env/{term}", value, 0)
    logger.scalar("eval/env_return", result.performance.episode_return, 0)
    logger.scalar("time/elapsed_s", elapsed, 0)
    final = result.history[-1] if result.history else {}
    metrics = {
        "algo": settings.name,
        "env": cfg.env.name,
        "seed": int(cfg.seed),
        "score": score.name,
        "score_source": _score_source(cfg.score),
        "n_notes": len(score.notes),
        "control_hz": 1.0 / setup.dt,
        "n_steps": setup.n_steps(score),
        "iterations": len(result.history),
        "objective": {k: v for k, v in final.items()},
        "eval": {k: ev[k] for k in HEADLINE},
        "per_pad": ev["per_pad"],
        "styles": [setup.style_names[n.pad][s] for n, s in zip(score.notes, result.styles, strict=False)],
        "window_shift_ms": [float(s) * 1e3 for s in result.shifts],
        "stroke_gains": result.gains,  # per note (algo.follow_velocity), else null
        "rounds": result.rounds,
        "calibration": result.calibration,
        "env_reward_terms": result.performance.reward_terms,
        "elapsed_s": elapsed,
    }
    (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    logger.hparams(cfg, {f"hparams/{k}": ev[k] for k in ("f1", "timing_mean_abs_ms", "velocity_error")
                         if ev[k] is not None})  # fmt: skip
    logger.close()
    return metrics


def summary_table(metrics: dict) -> str:
    """A few lines with the run's headline figures, for the terminal."""
    ev = metrics["eval"]
    lines = [
        f"{metrics['algo']} on {metrics['env']}: score {metrics['score']!r} ({metrics['n_notes']} notes), "
        f"{metrics['iterations']} optimiser steps, {len(metrics['rounds'])} timing round(s), "
        f"{metrics['elapsed_s']:.1f} s",
        summary_line(ev),
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------ evaluate.py


def _same_score(a: Score, b: Score) -> bool:
    return len(a.notes) == len(b.notes) and all(
        x.pad == y.pad and x.velocity == y.velocity and math.isclose(x.time_s, y.time_s, abs_tol=1e-6)
        for x, y in zip(a.notes, b.notes, strict=False)
    )


POLICY_HINT = "python train.py experiment=drum_sac"


def _run_config(run_dir: Path) -> DictConfig:
    """The training config of a drumming run folder (trajectory or policy), or a BlendError naming the fix."""
    if not run_dir.is_dir():
        raise BlendError(f"run folder {run_dir} does not exist; make one with `{TRAIN_HINT}` (a trajectory) or "
                         f"`{POLICY_HINT}` (a learned policy)")
    config_path = run_dir / ".hydra" / "config.yaml"
    if not config_path.is_file():
        raise BlendError(f"{run_dir} is not a run folder (it has no .hydra/config.yaml); make one with `{TRAIN_HINT}`")
    try:
        cfg = OmegaConf.load(config_path)
    except Exception as exc:
        raise BlendError(f"cannot read {config_path} ({exc}); make a new run with `{TRAIN_HINT}`") from exc
    name = cfg.get("experiment_name") if isinstance(cfg, DictConfig) else None
    kind = cfg.get("env", {}).get("kind") if isinstance(cfg, DictConfig) else None
    if name == "neural_blend" and kind == "drumkit":
        raise BlendError(f"{run_dir} is a drum_blend run holding several policies; pick one, e.g. "
                         f"run={run_dir / 'modes' / 'value'} (or any folder under {run_dir / 'modes'} and "
                         f"{run_dir / 'subpolicies'})")
    if name == "drum_trajopt" or (name == "neural" and kind == "drumkit"):
        return cfg
    raise BlendError(f"{run_dir} is a {name!r} run on env {kind!r}, not a drumming run; make one with `{TRAIN_HINT}` "
                     f"(a trajectory) or `{POLICY_HINT}` (a learned policy)")


def evaluate_run(cfg: DictConfig) -> dict:
    """``python evaluate.py``: play a score with a run's trajectory and write the evaluation files."""
    import torch

    torch.set_num_threads(max(1, int(cfg.threads)))
    say = _progress(bool(cfg.progress))
    if cfg.run is None:
        from blend_rl.drum.policy import shipped_policy_dir

        run_dir = shipped_policy_dir()
        say(f"no run= given: playing the shipped default policy ({run_dir})")
    else:
        run_dir = Path(cfg.run)
    train_cfg = _run_config(run_dir)
    if train_cfg.experiment_name == "neural":
        from blend_rl.drum.policy import evaluate_policy_run

        return evaluate_policy_run(cfg, run_dir, train_cfg, default=cfg.run is None, say=say)
    out_dir = Path(cfg.out) if cfg.out is not None else run_dir
    try:
        stored = load_trajectory(run_dir / "trajectory.npz")
    except TrajectoryError as exc:
        raise BlendError(str(exc)) from exc
    t_start = time.perf_counter()
    try:
        setup = DrumSetup(drumkit_options(train_cfg.env), render=bool(cfg.video))
    except ValueError as exc:
        raise BlendError(str(exc)) from exc
    try:
        meta = stored.meta
        if (meta.get("kit") != kit_dict(setup) or not math.isclose(meta.get("dt", -1), setup.dt)
                or not math.isclose(meta.get("count_in_s", -1), setup.count_in_s)
                or not math.isclose(meta.get("tail_s", -1), setup.tail_s)):  # fmt: skip
            raise BlendError(f"{stored.path} was made for another kit or timing than {run_dir}/.hydra/config.yaml "
                             f"describes; recreate it with `{TRAIN_HINT}`")  # fmt: skip
        try:
            score = stored.score if cfg.score is None else _load_score(setup, cfg.score)
        except ValueError as exc:
            raise BlendError(str(exc)) from exc
        out_dir.mkdir(parents=True, exist_ok=True)
        if _same_score(score, stored.score):
            targets, source, trajectory = stored.targets, "stored trajectory", str(stored.path)
            if targets.shape[0] != setup.n_steps(score):
                raise BlendError(f"{stored.path} has {targets.shape[0]} steps, the score needs {setup.n_steps(score)}; "
                                 f"recreate it with `{TRAIN_HINT}`")  # fmt: skip
            say(f"playing the stored trajectory of {run_dir} (made for {score.name!r})")
        else:
            settings = TrajOptSettings.from_mapping(OmegaConf.to_container(train_cfg.algo, resolve=True))
            say(f"score {score.name!r} is not the one {run_dir} was made for ({stored.score.name!r}): re-optimising "
                "with the run's settings")  # fmt: skip
            result = optimise_score(setup, score, settings, progress=say)
            save_trajectory(out_dir / "eval_trajectory.npz", setup, result, settings)
            targets, source, trajectory = result.targets, "re-optimised", str(out_dir / "eval_trajectory.npz")
        files = ["hits.csv", "eval.json", "timeline.png"]
        if cfg.video:
            perf = record_video(out_dir / "performance.mp4", setup, score, targets, fps=int(cfg.video_fps),
                                rate=int(cfg.audio_rate))  # fmt: skip
            files.append("performance.mp4")
        else:
            perf = play_targets(setup, score, targets)
        ev = write_evaluation(out_dir, setup.pads, score, perf, window_s=float(cfg.window_s),
                              extra={"run": str(run_dir), "source": source, "trajectory": trajectory,
                                     "elapsed_s": time.perf_counter() - t_start})  # fmt: skip
    finally:
        setup.close()
    print(f"\nevaluation of {run_dir} on {score.name!r} ({source}) -> {out_dir.resolve()}: {', '.join(files)}")
    print(summary_line(ev))
    return ev
