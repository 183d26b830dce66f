"""``experiment=sac_gym`` (``runner: neural``): one neural learner on one env, one off-policy loop.

Read top to bottom:

1. build the env once to read its signature (observation size, action space) and, with ``resume=<run>``, load
   that run's newest readable checkpoint, refusing a run of another algorithm or env; the run then goes on in
   that folder;
2. build the algorithm (SAC or soft-Q: a loss module, its policy, optimisers, target updater), the shaping seam
   (``(None, None)`` for ``shaping=none``), the replay buffer and the :class:`TrainingState`, restored from the
   checkpoint when resuming;
3. build the collector on the training env, a separate eval env, the logger and the checkpointer, and run
   :func:`blend_rl.neural.loop.train` until ``algo.frames`` frames or SIGTERM (which checkpoints and exits 0);
4. write ``policy.pt`` (what a later run loads with :func:`blend_rl.neural.checkpoint.load_policy`),
   ``metrics.json``, ``curves.csv`` and the TensorBoard hyperparameters.
"""

from __future__ import annotations

import logging
import random
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from blend_rl.curves import auc
from blend_rl.logging import Logger
from blend_rl.run_folder import atomic_write, write_results
from blend_rl.shaping.modes import zero_shot_modes

log = logging.getLogger(__name__)


def _check_groups(cfg: DictConfig) -> None:
    missing = [k for k in ("collector", "checkpoint") if cfg.get(k) is None]
    if missing:
        raise ValueError(
            f"runner=neural needs the config groups {missing}; start from "
            f"`python train.py experiment=sac_gym`, which selects them"
        )


def run_neural(cfg: DictConfig, run_dir: str | Path) -> dict:
    """Train ``cfg.algo`` on ``cfg.env`` into ``run_dir`` (or continue ``cfg.resume``); returns ``metrics.json``."""
    # TorchRL is imported here, not at the top: blend_rl.run imports this module for every experiment.
    from blend_rl.neural.checkpoint import (
        BEST_POLICY_FILE,
        load_buffer_file,
        load_latest_checkpoint,
        load_policy,
        make_checkpointer,
        restore_rng,
        run_signature,
        save_policy,
    )
    from blend_rl.neural.envs import EVAL_SEED_OFFSET, env_signature, make_env, make_shaping
    from blend_rl.neural.loop import TrainingState, make_collector, make_replay_buffer, train
    from blend_rl.neural.losses import make_algorithm
    from blend_rl.shaping.factory import make_q_prior

    _check_groups(cfg)
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines (storage allocation) clutter stdout
    seed = int(cfg.seed)
    np.random.seed(seed)
    random.seed(seed)

    # 1. env signature, and the checkpoint to resume from
    probe = make_env(cfg.env)
    sig = env_signature(probe)
    probe.close()
    signature = run_signature(cfg, sig)
    payload = ckpt_path = None
    if cfg.get("resume"):
        payload, ckpt_path = load_latest_checkpoint(cfg.resume, signature)
        run_dir = Path(cfg.resume)  # a resumed run goes on in its own folder: checkpoints and curves continue
        log.info(
            "resuming %s from %s (frame %d, %d pre-training updates)",
            run_dir,
            ckpt_path.name,
            payload["frames"],
            int(payload["state"]["counters"].get("pretrained", 0)),
        )
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    hydra_cfg = run_dir / ".hydra" / "config.yaml"
    if not hydra_cfg.is_file():  # a nested run (or one without Hydra): later runs still find the config there
        hydra_cfg.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(hydra_cfg) as tmp:
            OmegaConf.save(cfg, tmp, resolve=True)

    shaping = cfg.get("shaping")
    mode = str(shaping.modes[0]) if shaping is not None and shaping.get("modes") else "none"
    if mode in zero_shot_modes("neural"):
        return _run_zero_shot(cfg, run_dir, sig, mode)

    # 2. algorithm, shaping seam, replay buffer, training state
    device = torch.device(cfg.device)
    # q_init / gpi_init: the critic is a residual over the sub-policies' sum_i Q_i / max_i Q^{pi_i}_r (else None)
    prior_cost = None
    if mode == "gpi_init":  # the successor critics are fitted first (or read back on resume): the mode's cost
        from blend_rl.neural.gpi import make_gpi_prior

        q_prior, prior_cost = make_gpi_prior(cfg, sig, run_dir, device=cfg.device)
        log.info(
            "gpi_init: prior max_i Q^{pi_i}_r from successor critics fitted on %d frames (%d updates, last TD "
            "errors %s)",
            prior_cost["frames"],
            prior_cost["updates"],
            [f"{x:.3g}" for x in prior_cost["loss"]],
        )
    else:
        q_prior = make_q_prior(cfg, env_signature=sig, load_policy=load_policy, device=cfg.device)
    algo = make_algorithm(cfg.algo, sig, device, q_prior=q_prior)
    env_transforms, rb_transform = make_shaping(cfg, env_signature=sig, device=cfg.device)
    # shaping.scale_fade: the potential's scale, moved by the loop with the frame count (one object per transform)
    fades = [t.fade for t in [*(env_transforms or []), rb_transform] if getattr(t, "fade", None) is not None]
    state = TrainingState(algo=algo, replay_buffer=make_replay_buffer(cfg.algo, rb_transform, device))
    resumed_from = None
    if payload is not None:
        state.load_state_dict(payload["state"])
        if payload["buffer"]:
            state.load_buffer_state_dict(payload.get("buffer_data") or load_buffer_file(ckpt_path, payload["buffer"]))
            if state.frames < int(cfg.algo.frames):
                log.info(
                    "resuming %s at frame %d with its replay buffer (%d transitions), weights, optimisers, "
                    "temperature and random-number states as checkpointed; the envs start new episodes "
                    "(seeded %d + frames; an episode under way is not checkpointed), so the continuation is "
                    'not bit-identical to an uninterrupted run (README, "Faults and resuming")',
                    run_dir,
                    state.frames,
                    len(state.replay_buffer),
                    seed,
                )
        elif state.frames < int(cfg.algo.frames):
            msg = (
                f"resuming {run_dir} at frame {state.frames} with an empty replay buffer (its checkpoint holds "
                f"none: checkpoint.save_buffer=false); learning restarts after algo.init_random_frames="
                f"{int(cfg.algo.init_random_frames)} new frames are collected"
            )
            log.warning(msg)
        resumed_from = state.frames

    # 3. collector, eval env, logger, checkpointer; the loop
    # After a resume the envs start new episodes from new seeds (an env's internal state is not checkpointed).
    train_seed, eval_seed = seed + state.frames, seed + EVAL_SEED_OFFSET + state.frames
    collector = make_collector(cfg, algo.policy, transforms=env_transforms, frames_done=state.frames, seed=train_seed)
    eval_env = make_env(cfg.env, seed=eval_seed)
    evaluator = make_evaluator(cfg)
    # TensorBoard hides what the interrupted session logged after its checkpoint: past its frame, or during the
    # pre-training (whose scalars are indexed by update) past its updates. What was logged at that step came before
    # the checkpoint and stays.
    purge = None if payload is None else (resumed_from or state.pretrained) + 1
    logger = Logger.from_config(run_dir, cfg.logger, purge_step=purge)
    demo_rb = None
    if cfg.algo.get("demos"):  # demonstrations: a buffer of their own, pre-training once (neural/demo_replay.py)
        from blend_rl.neural.demo_replay import demo_buffer, online_batch_size

        demo_rb = demo_buffer(cfg, transforms=env_transforms, rb_transform=rb_transform)
        todo = int(cfg.algo.pretrain_updates) - state.pretrained
        if todo > 0 and state.frames == 0:  # the loop does them first (and checkpoints them)
            log.info("pre-training on %d demonstration transitions: %d updates", len(demo_rb), todo)
        # mixed into online batches only when algo.demo_ratio gives them a share
        state.demo_rb = demo_rb if online_batch_size(cfg.algo) < int(cfg.algo.batch_size) else None
    checkpointer = make_checkpointer(cfg, run_dir, signature)
    bar = tqdm(
        total=int(cfg.algo.frames),
        initial=min(state.frames, int(cfg.algo.frames)),
        unit="frame",
        disable=not cfg.progress,
        desc=f"{cfg.algo.name} {cfg.env.name}",
        dynamic_ncols=True,
    )
    on_eval = None
    if evaluator is not None:  # keep the policy of the best validation F1 (drumming evaluations are noisy)
        best = [max((e["f1"] for e in state.evals if e.get("f1") is not None), default=-1.0)]

        def on_eval(st, entry):
            if entry.get("f1") is not None and entry["f1"] > best[0]:
                best[0] = entry["f1"]
                save_policy(run_dir, algo, cfg, sig, st.frames, filename=BEST_POLICY_FILE)

    if payload is not None:  # building the envs and the demonstration buffer may have drawn random numbers: go
        restore_rng(payload["state"]["rng"])  # on from the checkpoint's (a pre-training resume is then exact)
    t_start = time.perf_counter()
    try:
        result = train(
            cfg,
            state,
            collector=collector,
            eval_env=eval_env,
            logger=logger,
            checkpointer=checkpointer,
            bar=bar,
            evaluator=evaluator,
            on_eval=on_eval,
            pretrain_rb=demo_rb,
            schedules=fades,
        )
    finally:
        bar.close()
        collector.shutdown()
        eval_env.close()
        if evaluator is not None:
            evaluator.close()

    # 4. outputs
    if result.status == "completed":
        save_policy(run_dir, algo, cfg, sig, state.frames)
    demos_used = (
        None
        if demo_rb is None
        else {"file": str(cfg.algo.demos), "transitions": len(demo_rb), "pretrain_updates": state.pretrained}
    )
    x = [e["frames"] for e in state.evals]
    y = [e["return"] for e in state.evals]
    # ``mode``: the shaping mode of this learner (one per neural run; the report pairs runs of a sweep by seed).
    metrics = {
        "algo": algo.name,
        "env": cfg.env.name,
        "subreward": cfg.env.get("subreward"),
        "seed": seed,
        "x_unit": "frames",
        "optimal_return": None,  # unknown for function-approximation envs
        "budget": int(cfg.algo.frames),
        "status": result.status,
        "frames": state.frames,
        "updates": state.updates,
        "episodes": state.episodes,
        "resumed_from": resumed_from,
        "elapsed_s": state.elapsed_s,  # wall clock of the run over all its sessions, pre-training included
        "pretrain_s": state.pretrain_s,  # of which the demonstration pre-training updates
        "session_s": time.perf_counter() - t_start,
        "frames_per_s": result.frames_per_s,
        "updates_per_s": result.updates_per_s,
        "alpha": algo.alpha(),
        "checkpoint": result.checkpoint,
        "demos": demos_used,  # the demonstrations this run imitated (file, transitions, pre-training updates)
        "evals": state.evals,
        # gpi_init: the frames / updates its successor critics cost (not in frames: the learner's own)
        **({"gpi_init": prior_cost} if prior_cost is not None else {}),
        # none yet when SIGTERM came during the demonstration pre-training
        "modes": {
            mode: {"auc": auc(x, y), "final_return": y[-1], "best_return": max(y)}
            if y
            else {"auc": None, "final_return": None, "best_return": None}
        },
    }
    # the task's figures (drumming: the validation figures of the last evaluation and the F1 milestones)
    metrics["modes"][mode].update(task_summary(cfg, state.evals))
    write_results(run_dir, metrics, {mode: [(e["frames"], e["return"]) for e in state.evals]})
    if result.status == "completed":
        logger.hparams(
            cfg,
            {
                f"hparams/{mode}/auc": metrics["modes"][mode]["auc"],
                f"hparams/{mode}/final_return": y[-1],
                "hparams/frames_per_s": result.frames_per_s,
            },
        )
    logger.close()
    if result.status == "preempted":
        log.warning("SIGTERM: checkpoint %s written; continue with resume=%s", result.checkpoint, run_dir)
    return metrics


def _task(cfg: DictConfig):
    """The registered task of ``cfg.env.kind`` (:mod:`blend_rl.neural.task`), or None for the plain gymnasium kinds."""
    from blend_rl.neural.task import get_task

    return None if cfg.env.kind in ("gym", "taxi_onehot") else get_task(cfg.env.kind)


def make_evaluator(cfg: DictConfig):
    """The task's evaluation of a run (drum kit: :class:`~blend_rl.drum.policy.DrumEvaluator`), or None."""
    task = _task(cfg)
    return task.make_evaluator(cfg) if task is not None and task.make_evaluator is not None else None


def task_summary(cfg: DictConfig, evals: list[dict]) -> dict:
    """The task's figures for ``metrics.json`` ``modes.<mode>`` from the evaluations (drum kit: validation F1)."""
    task = _task(cfg)
    return task.summary(evals) if task is not None and task.summary is not None else {}


def _run_zero_shot(cfg: DictConfig, run_dir: Path, sig: dict, mode: str) -> dict:
    """``shaping=q_sum`` / ``max_q`` / ``gpi``: evaluate the composed sub-policies as they stand (no training of a
    learner; ``gpi`` first fits its successor critics on ``shaping.gpi_frames`` frames, reported as its cost)."""
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.neural.envs import EVAL_SEED_OFFSET, make_env
    from blend_rl.neural.loop import evaluate
    from blend_rl.shaping.factory import make_composed_policy

    runs = cfg.shaping.get("subpolicies")
    if not runs or isinstance(runs, str):
        raise ValueError(
            f"shaping={mode} composes sub-policies: list their run folders in shaping.subpolicies, "
            "e.g. shaping.subpolicies=[outputs/reach,outputs/push] (produce each with "
            "`python train.py experiment=sac_gym env=<env> env.subreward=<name>`)"
        )
    t0 = time.perf_counter()
    cost = None
    if mode == "gpi":  # the sub-policies' values on the task reward: critics fitted off-policy first
        from blend_rl.neural.gpi import make_gpi_policy

        policy, cost = make_gpi_policy(cfg, sig, device=cfg.device)
        log.info(
            "gpi: successor critics of %d sub-policies on %s fitted from %d frames (%d updates, last TD errors %s)",
            len(runs),
            cost["cumulants"],
            cost["frames"],
            cost["updates"],
            [f"{x:.3g}" for x in cost["loss"]],
        )
    else:
        policy = make_composed_policy(cfg, mode, env_signature=sig, load_policy=load_policy, device=cfg.device)
    eval_env = make_env(cfg.env, seed=int(cfg.seed) + EVAL_SEED_OFFSET)
    evaluator = make_evaluator(cfg)
    figures, video = {}, None
    try:
        ev = evaluate(policy, eval_env, cfg.algo.eval_episodes)
        if evaluator is not None:
            figures, video = evaluator(policy)
    finally:
        eval_env.close()
        if evaluator is not None:
            evaluator.close()
    ev.update(figures)
    logger = Logger.from_config(run_dir, cfg.logger)
    logger.scalar("eval/return", ev["return"], 0)
    logger.scalar("eval/return_full", ev["return_full"], 0)
    for key, value in figures.items():
        if value is not None:
            logger.scalar(f"eval/{evaluator.tag}/{key}", value, 0)
    if video is not None:
        logger.video("eval/video", video, 0, fps=evaluator.fps)
    budget = int(cfg.algo.frames)
    # gpi's cost: the frames its critics were fitted on (the curve starts there) and their updates
    spent = 0 if cost is None else int(cost["frames"])
    zero_shot = {"subpolicies": [str(r) for r in runs]}
    if cost is not None:
        zero_shot["gpi"] = cost
    metrics = {
        "algo": cfg.algo.name,
        "env": cfg.env.name,
        "subreward": cfg.env.get("subreward"),
        "seed": int(cfg.seed),
        "x_unit": "frames",
        "optimal_return": None,
        "budget": budget,
        "status": "completed",
        "frames": spent,
        "updates": 0 if cost is None else int(cost["updates"]),
        "episodes": int(cfg.algo.eval_episodes),
        "resumed_from": None,
        "elapsed_s": time.perf_counter() - t0,
        "zero_shot": zero_shot,
        "evals": [{"frames": spent, **ev}],
        # a flat curve over the budget: the baseline does not learn
        "modes": {mode: {"auc": ev["return"], "final_return": ev["return"], "best_return": ev["return"]}},
    }
    metrics["modes"][mode].update(task_summary(cfg, metrics["evals"]))
    write_results(run_dir, metrics, {mode: [(spent, ev["return"]), (max(budget, spent), ev["return"])]})
    logger.hparams(cfg, {f"hparams/{mode}/final_return": ev["return"]})
    logger.close()
    return metrics


def summary_table(metrics: dict) -> str:
    """Run summary and the evaluation curve (at most ~12 rows) for the terminal."""
    sub = f", sub-reward {metrics['subreward']}" if metrics.get("subreward") else ""
    if metrics.get("zero_shot"):
        mode, entry = next(iter(metrics["modes"].items()))
        gpi = metrics["zero_shot"].get("gpi")
        cost = "no training" if gpi is None else f"critics fitted on {gpi['frames']} frames ({gpi['updates']} updates)"
        return (
            f"{mode} (zero-shot) of {len(metrics['zero_shot']['subpolicies'])} {metrics['algo']} sub-policies on "
            f"{metrics['env']} (seed {metrics['seed']}): return {entry['final_return']:.2f} over "
            f"{metrics['episodes']} deterministic episodes, {cost}"
        )
    head = (
        f"{metrics['algo']} on {metrics['env']}{sub} (seed {metrics['seed']}): {metrics['status']} at "
        f"{metrics['frames']}/{metrics['budget']} frames, {metrics['updates']} updates, "
        f"{metrics['frames_per_s']:.0f} frames/s, {metrics['updates_per_s']:.0f} updates/s, alpha "
        f"{metrics['alpha']:.3g}"
    )
    if metrics["status"] == "preempted":
        head += f"\ncheckpoint written; continue with resume=<run folder> ({metrics['checkpoint']})"
    evals = metrics["evals"]
    if not evals:  # stopped during the demonstration pre-training
        demos = metrics.get("demos") or {}
        return head + f"\n{demos.get('pretrain_updates', 0)} pre-training updates done, no evaluation yet"
    step = max(1, -(-len(evals) // 12))
    shown = evals[::step] if evals[-1] in evals[::step] else evals[::step] + [evals[-1]]
    drum = "f1" in evals[-1]
    lines = [
        head,
        f"{'frames':>10}{'return':>12}{'full return':>14}{'length':>9}"
        + (f"{'val F1':>8}{'|dt| ms':>9}" if drum else ""),
    ]

    def _ms(v):
        return "n/a" if v is None else f"{v:.1f}"

    lines += [
        f"{e['frames']:>10}{e['return']:>12.2f}{e['return_full']:>14.2f}{e['length']:>9.0f}"
        + (f"{e['f1']:>8.3f}{_ms(e.get('timing_mean_abs_ms')):>9}" if drum else "")
        for e in shown
    ]
    if drum:
        m = next(iter(metrics["modes"].values()))
        reach = m.get("frames_to_f1_0.9")
        lines.append(
            f"validation scores: F1 {m['final_f1']:.3f} (best {m['best_f1']:.3f}), mean |timing error| "
            f"{_ms(m['final_timing_mean_abs_ms'])} ms, velocity error "
            f"{_ms(m['final_velocity_error'])}; F1 0.9 "
            + ("not reached" if reach is None else f"first at {reach} frames")
        )
    return "\n".join(lines)
