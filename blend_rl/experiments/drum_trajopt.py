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

``python evaluate.py run=<run> score=<file.mid> [video=true] [out=<dir>]`` runs :func:`evaluate_run`: it checks
evaluate's own keys first (:func:`check_evaluate_config`: one line, before anything is played), then plays the
run's stored trajectory when ``score`` is the score it was made for (or is left out), and otherwise re-optimises a
trajectory for the new score with the run's own settings (``env`` and ``algo`` of its ``.hydra/config.yaml``) and
saves it as ``eval_trajectory.npz`` next to the other files. It writes ``hits.csv``, ``eval.json``,
``timeline.png`` and, with ``video=true``, ``performance.mp4`` (rendered frames + synthesized drum audio) into the
evaluation's own folder ``<run>/evaluate/<score>_<seed>/`` (or ``out``), never into the run folder itself: the
training-time files stay as they were. A drumming policy run goes to :func:`blend_rl.drum.policy.evaluate_policy_run`,
any other neural run (Pusher, HalfCheetah, Taxi one-hot) to :func:`blend_rl.neural.evaluate.evaluate_gym_run`.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from blend_rl.config import load_saved_config
from blend_rl.drum.config import drumkit_options
from blend_rl.drum.evaluate import POLICY_HINT, record_video, write_evaluation
from blend_rl.drum.metrics import summary_line
from blend_rl.drum.trajopt import (
    TRAIN_HINT,
    DrumSetup,
    TrajectoryError,
    TrajOptSettings,
    kit_dict,
    load_trajectory,
    optimise_score,
    play_targets,
    save_trajectory,
)
from blend_rl.envs.drumkit.score import Score
from blend_rl.errors import BlendError
from blend_rl.logging import Logger
from blend_rl.run_folder import write_results

log = logging.getLogger(__name__)

__all__ = [
    "check_evaluate_config",
    "evaluate_run",
    "record_video",
    "run_drum_trajopt",
    "summary_table",
    "write_evaluation",
]

#: Headline figures of eval.json logged as eval/<key> scalars and kept in metrics.json.
HEADLINE = ("f1", "precision", "recall", "timing_mean_abs_ms", "timing_median_abs_ms", "timing_p95_abs_ms",
            "timing_max_abs_ms", "timing_signed_mean_ms", "velocity_error", "wrong_pad", "extra", "missed")  # fmt: skip


def _progress(enabled: bool, tag: str = "drum"):
    def say(msg: str) -> None:
        if enabled:
            print(f"[{tag}] {msg}", file=sys.stderr, flush=True)

    return say


def _score_source(spec: Any) -> Any:
    if isinstance(spec, (str, Path)):
        return str(spec)
    return OmegaConf.to_container(spec, resolve=True) if OmegaConf.is_config(spec) else spec


def _load_score(setup: DrumSetup, spec: Any) -> Score:
    if OmegaConf.is_config(spec):
        spec = OmegaConf.to_container(spec, resolve=True)
    return setup.load_score(spec)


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
        save_trajectory(run_dir / "trajectory.npz", setup, result, settings)  # atomic itself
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
    write_results(run_dir, metrics)  # no learning curves: metrics.json only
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


GYM_HINT = "python train.py experiment=sac_gym env=pusher"


def check_evaluate_config(cfg: DictConfig) -> None:
    """Evaluate's own keys, checked before anything is loaded or played: a BlendError naming the key and the fix."""

    def bad(key: str, rule: str) -> BlendError:
        return BlendError(f"{key}={cfg.get(key)!r}: must be {rule}")

    window = float(cfg.window_s)
    if not (math.isfinite(window) and window > 0):
        raise bad("window_s", "a positive number of seconds (the +- onset matching window, e.g. window_s=0.05)")
    for key, low in (("episodes", 1), ("video_fps", 1), ("audio_rate", 8000), ("threads", 1)):
        if int(cfg[key]) < low:
            raise bad(key, f"an integer >= {low}")
    for key in ("video_width", "video_height"):
        if int(cfg[key]) < 16 or int(cfg[key]) % 2:
            raise bad(key, "an even number of pixels >= 16 (H.264 needs even frame sizes)")
    if int(cfg.seed) < 0:
        raise bad("seed", "an integer >= 0 (gymnasium and numpy seeds are non-negative)")
    if str(cfg.policy) not in ("final", "best"):
        raise bad("policy", "final (policy.pt) or best (policy_best.pt)")


def _run_config(run_dir: Path) -> DictConfig:
    """The training config of a run folder evaluate.py can play (drumming or neural), or a BlendError naming the fix."""
    if not run_dir.is_dir():
        raise BlendError(
            f"run folder {run_dir} does not exist; make one with `{TRAIN_HINT}` (a trajectory), "
            f"`{POLICY_HINT}` (a learned drumming policy) or `{GYM_HINT}` (a gymnasium policy)"
        )
    config_path = run_dir / ".hydra" / "config.yaml"
    if not config_path.is_file():
        raise BlendError(f"{run_dir} is not a run folder (it has no .hydra/config.yaml); make one with `{TRAIN_HINT}`")
    try:
        cfg = load_saved_config(config_path)  # data: ${oc.env:...} and other resolvers in it are never evaluated
    except Exception as exc:
        raise BlendError(f"cannot read {config_path} ({exc}); make a new run with `{TRAIN_HINT}`") from exc
    name = cfg.get("experiment_name") if isinstance(cfg, DictConfig) else None
    env = cfg.get("env") if isinstance(cfg, DictConfig) else None
    kind = env.get("kind") if isinstance(env, DictConfig) else None
    if name == "neural_blend":
        what = "drum_blend" if kind == "drumkit" else "blend"
        raise BlendError(
            f"{run_dir} is a {what} run holding several policies; pick one, e.g. "
            f"run={run_dir / 'modes' / 'value'} (or any folder under {run_dir / 'modes'} and "
            f"{run_dir / 'subpolicies'})"
        )
    if name == "drum_trajopt" or (name == "neural" and kind in ("drumkit", "gym", "taxi_onehot")):
        return cfg
    raise BlendError(
        f"{run_dir} is a {name!r} run on env {kind!r}, which evaluate.py does not play (tabular runs "
        f"report their exact evaluation in metrics.json); it plays runs of `{TRAIN_HINT}` (a "
        f"trajectory), `{POLICY_HINT}` (a drumming policy) and `{GYM_HINT}` (a gymnasium policy)"
    )


def evaluate_run(cfg: DictConfig) -> dict:
    """``python evaluate.py``: play a run's trajectory or policy; the evaluation files go into their own folder."""
    check_evaluate_config(cfg)
    import torch

    from blend_rl.drum.policy import check_out, evaluate_folder, video_options

    torch.set_num_threads(max(1, int(cfg.threads)))
    say = _progress(bool(cfg.progress))
    if cfg.run is None:
        from blend_rl.drum.policy import shipped_policy_dir

        run_dir = shipped_policy_dir()
        say(f"no run= given: playing the shipped default policy ({run_dir})")
    else:
        run_dir = Path(cfg.run)
    train_cfg = _run_config(run_dir)
    if train_cfg.experiment_name == "neural" and train_cfg.env.kind != "drumkit":
        from blend_rl.neural.evaluate import evaluate_gym_run

        check_out(cfg, run_dir)
        return evaluate_gym_run(cfg, run_dir, train_cfg, say=_progress(bool(cfg.progress), "evaluate"))
    if train_cfg.experiment_name == "neural":
        from blend_rl.drum.policy import evaluate_policy_run

        return evaluate_policy_run(cfg, run_dir, train_cfg, default=cfg.run is None, say=say)
    check_out(cfg, run_dir)
    try:
        stored = load_trajectory(run_dir / "trajectory.npz")
    except TrajectoryError as exc:
        raise BlendError(str(exc)) from exc
    t_start = time.perf_counter()
    try:
        setup = DrumSetup(video_options(cfg, drumkit_options(train_cfg.env)), render=bool(cfg.video))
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
        out_dir = evaluate_folder(cfg, run_dir, score.name)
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
