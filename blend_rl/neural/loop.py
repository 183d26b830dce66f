"""The one off-policy training loop, and :class:`TrainingState`, everything in it that changes while it runs.

Read :func:`train` top to bottom: a run with demonstrations first does its pre-training updates on them
(:func:`pretrain`, checkpointed every ``checkpoint.pretrain_every`` updates); then a TorchRL
collector yields ``collector.frames_per_batch`` frames at a time (the
first ``algo.init_random_frames`` drawn uniformly from the action space); they are logged per finished episode and
stored in a ``TensorDictReplayBuffer`` on ``LazyTensorStorage``; then ``utd_ratio`` gradient updates per collected
frame each sample a batch (through the optional replay-buffer transform: shaping on sample), sum the loss module's
``loss_*`` terms, step the optimisers and the ``SoftUpdate`` of the target networks. Between batches the loop
evaluates the deterministic policy on the separate eval env every ``algo.eval_every`` frames, writes scalars every
``algo.log_every`` frames and a checkpoint every ``checkpoint.every`` frames; on SIGTERM it writes a checkpoint and
returns ``"preempted"``.

Every algorithm runs through the same loop: only its :class:`~blend_rl.neural.losses.Algorithm` differs.
"""

from __future__ import annotations

import signal
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from omegaconf import DictConfig
from tensordict import TensorDict, TensorDictBase
from torchrl.data import TensorDictReplayBuffer
from torchrl.envs import EnvBase

from blend_rl.neural.checkpoint import Checkpointer, capture_rng, restore_rng
from blend_rl.neural.collectors import COLLECTOR_BACKENDS, DISTRIBUTED_LAUNCHERS, make_collector, random_frames_left
from blend_rl.neural.demo_replay import behaviour_cloning_loss, select_loss_keys
from blend_rl.neural.envs import RAW_REWARD_KEY
from blend_rl.neural.episodes import EpisodeTracker, evaluate, on_env_device
from blend_rl.neural.losses import Algorithm
from blend_rl.neural.replay import LeanSampler, make_replay_buffer
from blend_rl.neural.updates import LossStats, NonFiniteLossError, check_finite, graph_update, update
from blend_rl.run_folder import end_unscoped_stop, note_stop, stop_requested

# What other modules import from here (the loop's parts live in collectors / replay / updates / episodes); the
# loop itself calls ``update`` through this module's name, so patching ``loop.update`` reaches every update.
__all__ = [
    "COLLECTOR_BACKENDS",
    "DISTRIBUTED_LAUNCHERS",
    "EpisodeTracker",
    "LeanSampler",
    "LossStats",
    "NonFiniteLossError",
    "Preemption",
    "TrainResult",
    "TrainingState",
    "check_finite",
    "evaluate",
    "graph_update",
    "make_collector",
    "make_replay_buffer",
    "make_update_step",
    "on_env_device",
    "pretrain",
    "random_frames_left",
    "train",
    "update",
]


# ------------------------------------------------------------------------------------------------------- state


@dataclass
class TrainingState:
    """All mutable training state in one object: what a checkpoint saves and a resume restores.

    The algorithm (modules, target networks, optimisers, temperature, all inside ``algo``), the replay buffer,
    counters, the evaluation history, and (in :meth:`state_dict`) the torch / numpy / python RNG states.
    """

    algo: Algorithm
    replay_buffer: TensorDictReplayBuffer
    frames: int = 0  # env frames collected (the x-axis)
    updates: int = 0  # gradient updates done
    episodes: int = 0  # finished training episodes
    update_credit: float = 0.0  # fractional updates owed (utd_ratio * frames is rarely an integer)
    last_eval: int = -1  # frame of the last evaluation (-1: none yet)
    last_log: int = 0
    last_checkpoint: int = 0
    elapsed_s: float = 0.0  # wall-clock training time over all sessions of this run
    evals: list = field(default_factory=list)  # [{"frames", "return", "return_full", "length"}]
    pretrained: int = 0  # demonstration pre-training updates done (blend_rl.neural.demo_replay)
    pretrain_s: float = 0.0  # wall-clock time of those updates (also counted in elapsed_s)
    demo_rb: TensorDictReplayBuffer | None = None  # demonstrations (rebuilt on resume, never checkpointed)

    def state_dict(self) -> dict:
        a = self.algo
        return {
            "loss": {k: v.detach().cpu().clone() for k, v in a.loss.state_dict().items()},
            "optimizers": {name: opt.state_dict() for name, opt in a.optimizers.items()},
            "counters": {
                "frames": self.frames,
                "updates": self.updates,
                "episodes": self.episodes,
                "update_credit": self.update_credit,
                "last_eval": self.last_eval,
                "last_log": self.last_log,
                "last_checkpoint": self.last_checkpoint,
                "elapsed_s": self.elapsed_s,
                "pretrained": self.pretrained,
                "pretrain_s": self.pretrain_s,
            },
            "evals": [dict(e) for e in self.evals],
            "rng": capture_rng(),
        }

    def load_state_dict(self, sd: dict) -> None:
        a = self.algo
        a.loss.load_state_dict(sd["loss"])
        if set(sd["optimizers"]) != set(a.optimizers):
            raise ValueError(
                f"checkpoint optimisers {sorted(sd['optimizers'])} do not match this algorithm's "
                f"{sorted(a.optimizers)} (was algo.learn_alpha changed?)"
            )
        for name, opt in a.optimizers.items():
            opt.load_state_dict(sd["optimizers"][name])
        c = sd["counters"]
        self.frames, self.updates, self.episodes = int(c["frames"]), int(c["updates"]), int(c["episodes"])
        self.update_credit, self.elapsed_s = float(c["update_credit"]), float(c["elapsed_s"])
        self.last_eval, self.last_log, self.last_checkpoint = (
            int(c["last_eval"]),
            int(c["last_log"]),
            int(c["last_checkpoint"]),
        )
        self.pretrained = int(c.get("pretrained", 0))
        self.pretrain_s = float(c.get("pretrain_s", 0.0))
        self.evals = [dict(e) for e in sd["evals"]]
        restore_rng(sd["rng"])

    def buffer_state_dict(self) -> dict:
        """The stored transitions (only the filled part) and the writer's cursor: a resume learns on from them."""
        rb = self.replay_buffer
        n = len(rb)
        data = rb.storage.get(torch.arange(n)) if n else None
        return {
            "length": n,
            "data": None if data is None else data.cpu().to_dict(),
            "writer": dict(rb.writer.state_dict()),
        }

    def load_buffer_state_dict(self, sd: dict) -> None:
        n = int(sd["length"])
        if n == 0:
            return
        rb = self.replay_buffer
        capacity = rb.storage.max_size
        data = TensorDict(sd["data"], batch_size=[n])
        if n > capacity:  # the run's buffer capacity shrank: keep the newest transitions (slot order is lost)
            data = data[-capacity:]
        rb.extend(data)
        # The writer's cursor only means the same slot in a buffer of the same size, full: a budget extension grows
        # the capacity (min(buffer_size, frames)), and the saved cursor (0 after a wrap) would then write past the
        # stored part, so that sampling drew never-written slots (NaN losses). Else extend's cursor (n) is right.
        if n == capacity:
            rb.writer.load_state_dict(sd["writer"])


# ------------------------------------------------------------------------------------------------ one update


def make_update_step(cfg: DictConfig, algo: Algorithm) -> Callable[..., TensorDictBase]:
    """``step(batch, frames, extra=None) -> loss outputs``: :func:`update` as ``algo.compile`` / ``algo.cudagraphs``
    ask (both off by default).

    ``algo.compile``: ``torch.compile`` of the loss module's forward (its backward is compiled with it), mode
    ``algo.compile_mode``; the optimisers stay eager (fused Adam). ``algo.cudagraphs`` (device=cuda only, refused
    earlier otherwise by :func:`blend_rl.run.run`): tensordict's ``CudaGraphModule`` over :func:`graph_update`,
    replayed after 5 warm-up calls; the finite-loss check runs on its output, so a non-finite update has been
    applied when it stops the run. Updates with extra terms (behaviour cloning) take the eager :func:`update`.
    """
    a = cfg.algo
    grad_clip = a.grad_clip
    loss = None
    if a.get("compile", False):
        loss = torch.compile(algo.loss.forward, mode=a.get("compile_mode"))

    def eager(batch, frames, extra=None):
        return update(
            algo, batch, grad_clip=grad_clip, frames=frames, extra=extra, loss=loss if extra is None else None
        )

    if not a.get("cudagraphs", False):
        return eager
    from tensordict.nn import CudaGraphModule

    captured = CudaGraphModule(
        graph_update(algo, grad_clip=grad_clip, loss=loss),
        warmup=5,
        in_keys=[],
        out_keys=[],
        device=torch.device(cfg.device),
    )

    def step(batch, frames, extra=None):
        if extra is not None:
            return eager(batch, frames, extra)
        out = captured(batch)
        check_finite(out, frames, applied=True)
        return out

    return step


# ------------------------------------------------------------------------------------------------ pre-training


def pretrain(
    state,
    demo_rb: TensorDictReplayBuffer,
    total: int,
    *,
    batch_size: int,
    device,
    grad_clip: float | None = None,
    logger=None,
    log_every: int = 1000,
    checkpoint: Callable[[], None] | None = None,
    checkpoint_every: int = 0,
    stop: Callable[[], bool] | None = None,
    progress: bool = False,
) -> None:
    """Pre-training updates on demonstration batches, from ``state.pretrained`` up to ``total``.

    Each one is an ordinary :func:`update` on ``loss_qvalue`` (the critic's SAC loss, computed
    alone by ``LeanSACLoss.critic_loss``) and ``loss_bc`` (behaviour cloning of the actor), and counts in
    ``state.pretrained``; ``state.pretrain_s`` adds their wall-clock time.

    Args:
        state: the :class:`~blend_rl.neural.loop.TrainingState` (its ``algo`` is trained, its counters advance).
        log_every: updates between the ``pretrain/`` scalars (interval means; x-axis: pre-training updates).
        checkpoint: called every ``checkpoint_every`` updates (not after the last one: the loop goes on), so that a
            kill loses at most that many updates; a resume continues from ``state.pretrained``.
        stop: polled before every update; True (SIGTERM) ends the pre-training early, for the caller to checkpoint.
        progress: show a tqdm bar of the updates.
    """
    from tqdm.auto import tqdm

    algo = state.algo
    if "critic" not in algo.optimizers or "actor" not in algo.optimizers:
        raise ValueError("algo.pretrain_updates needs an actor-critic algorithm (algo=sac)")
    if log_every < 1:
        raise ValueError(f"algo.pretrain_log_every={log_every} must be >= 1")
    t0 = time.perf_counter()
    stats, window = LossStats(), [t0, state.pretrained]  # the current logging interval: its means, start, updates
    extra = {"loss_bc": lambda b: behaviour_cloning_loss(algo, b)}
    bar = tqdm(
        total=int(total),
        initial=state.pretrained,
        unit="update",
        desc="pre-training",
        disable=not progress,
        dynamic_ncols=True,
        leave=False,
    )
    try:
        while state.pretrained < total and not (stop is not None and stop()):
            with warnings.catch_warnings():  # the buffer's batch size is the online share; here it is the whole batch
                warnings.filterwarnings("ignore", message="Got conflicting batch_sizes")
                batch = demo_rb.sample(batch_size).to(device)
            out = update(
                algo,
                batch,
                grad_clip=grad_clip,
                frames=0,
                extra=extra,
                terms=("loss_qvalue", "loss_bc"),
                loss=algo.loss.critic_loss,
            )  # not forward: its actor loss would be dropped
            state.pretrained += 1
            bar.update(1)
            stats.add(out.select("loss_bc", "loss_qvalue"))
            if logger is not None and (state.pretrained % log_every == 0 or state.pretrained == total):
                now, means = time.perf_counter(), stats.pop()
                logger.scalar("pretrain/bc", means["loss_bc"], state.pretrained)
                logger.scalar("pretrain/loss_qvalue", means["loss_qvalue"], state.pretrained)
                logger.scalar(
                    "pretrain/updates_per_s",
                    (state.pretrained - window[1]) / max(now - window[0], 1e-9),
                    state.pretrained,
                )
                window[:] = [now, state.pretrained]
            if (
                checkpoint is not None
                and checkpoint_every > 0
                and state.pretrained % checkpoint_every == 0
                and state.pretrained < total
            ):
                checkpoint()
    finally:
        bar.close()
        state.pretrain_s += time.perf_counter() - t0
    if logger is not None and state.pretrained >= total:
        logger.scalar("time/pretrain_s", state.pretrain_s, 0)


# ----------------------------------------------------------------------------------------------------- SIGTERM


class Preemption:
    """Context manager: while active, SIGTERM and SIGINT (Ctrl-C) only set :attr:`requested` (the loop then
    checkpoints and stops); the job-level record (:func:`blend_rl.run_folder.note_stop`) tells the caller which
    signal came, and a second one ends the process at once. A stop requested before the loop starts counts too."""

    def __init__(self):
        self.requested = False
        self._previous = {}

    def _handler(self, signum, frame):
        note_stop(signum)
        self.requested = True

    def __enter__(self):
        self.requested = stop_requested()
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGTERM, signal.SIGINT):
                self._previous[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous = {}
        end_unscoped_stop()
        return False


# -------------------------------------------------------------------------------------------------------- loop


@dataclass
class TrainResult:
    status: str  # "completed" | "preempted"
    frames_per_s: float  # this session's collected frames per wall-clock second (updates included)
    updates_per_s: float
    checkpoint: str | None  # the last checkpoint written


def train(
    cfg: DictConfig,
    state: TrainingState,
    *,
    collector,
    eval_env: EnvBase,
    logger,
    checkpointer: Checkpointer,
    bar=None,
    on_update: Callable[[TrainingState, TensorDictBase], None] | None = None,
    evaluator: Callable | None = None,
    on_eval: Callable[[TrainingState, dict], None] | None = None,
    pretrain_rb: TensorDictReplayBuffer | None = None,
    schedules: list | None = None,
) -> TrainResult:
    """Run the loop until ``algo.frames`` frames or SIGTERM (see the module docstring).

    Args:
        cfg: the run config (``algo``, ``collector`` keys are read).
        state: the training state, fresh or restored from a checkpoint; updated in place.
        collector: from :func:`make_collector` with ``state.algo.policy``.
        eval_env: the separate evaluation env.
        logger: a :class:`blend_rl.logging.Logger`; step axis = frames.
        checkpointer: writes ``<run>/checkpoints/``.
        bar: optional tqdm bar (advanced by frames).
        on_update: called after every gradient update with the state and the detached loss outputs.
        evaluator: an env-specific evaluation run after the return one, ``evaluator(policy) -> (figures, video)``
            (e.g. :class:`blend_rl.drum.policy.DrumEvaluator`: onset F1 and timing on validation scores); the
            figures go to ``eval/<env kind>/<name>`` and into the evaluation history, the video (``(T, H, W, 3)``
            uint8 or None) to ``eval/video``.
        on_eval: called after every evaluation with the state and its ``evals`` entry.
        pretrain_rb: the demonstrations (:func:`blend_rl.neural.demo_replay.demo_buffer`): before the first frame, the
            loop does what is left of ``algo.pretrain_updates`` pre-training updates on them, writing a checkpoint
            every ``checkpoint.pretrain_every`` updates (a resume goes on from the last one) and stopping at SIGTERM.
        schedules: objects with ``at_frames(frames)`` and ``scale`` moved with the frame count (the shaping
            potentials' :class:`~blend_rl.shaping.transform.PotentialFade`, ``shaping.scale_fade``).
    """
    schedules = list(schedules or ())
    a = cfg.algo
    algo, rb = state.algo, state.replay_buffer
    device = torch.device(cfg.device)
    # Local worker processes act with copies of the policy, refreshed after the updates; the distributed
    # collector sends the weights itself before each batch.
    multi = int(cfg.collector.num_workers) > 1 and cfg.collector.get("backend", "local") == "local"
    tracker, stats = EpisodeTracker(), LossStats()
    lean = LeanSampler(rb) if LeanSampler.applies(rb) else None  # a plain buffer: only the loss keys, preallocated
    update_step = make_update_step(cfg, algo)  # update(), or compiled / CUDA-graphed (algo.compile, algo.cudagraphs)
    t0 = time.perf_counter()  # start of the wall-clock slice not yet added to state.elapsed_s

    def checkpoint_now() -> None:
        nonlocal t0
        now = time.perf_counter()
        state.elapsed_s, t0 = state.elapsed_s + now - t0, now
        checkpointer.save(state)

    def run_eval() -> None:
        result = evaluate(algo.policy, eval_env, a.eval_episodes)
        if evaluator is not None:
            figures, video = evaluator(algo.policy)
            prefix = getattr(evaluator, "tag", "env")
            for key, value in figures.items():
                if value is not None:
                    logger.scalar(f"eval/{prefix}/{key}", value, state.frames)
            if video is not None:
                logger.video("eval/video", video, state.frames, fps=getattr(evaluator, "fps", 25))
            result.update(figures)
        state.evals.append({"frames": state.frames, **result})
        state.last_eval = state.frames
        if on_eval is not None:
            on_eval(state, state.evals[-1])
        for key in ("return", "return_full", "length"):
            logger.scalar(f"eval/{key}", result[key], state.frames)
        if bar is not None:
            bar.set_postfix_str(f"eval return {result['return']:.1f}")

    def log_interval() -> None:
        now = time.perf_counter()
        for key, value in stats.pop().items():
            if key == "alpha":  # the loss reports it per update; logged once below, the value at this frame
                continue
            logger.scalar(
                f"shaping/{key[len('shaping_') :]}_mean" if key.startswith("shaping_") else f"train/{key}",
                value,
                state.frames,
            )
        logger.scalar("train/alpha", algo.alpha(), state.frames)
        if algo.q_prior is not None:
            logger.scalar("shaping/prior_weight", algo.q_prior.weight, state.frames)
        for fade in schedules:
            logger.scalar("shaping/potential_scale", fade.scale, state.frames)
        logger.scalar("train/buffer_size", len(rb), state.frames)
        logger.scalar("time/frames_per_s", (state.frames - interval[1]) / (now - interval[0]), state.frames)
        logger.scalar("time/updates_per_s", (state.updates - interval[2]) / (now - interval[0]), state.frames)
        logger.scalar("time/elapsed_s", state.elapsed_s + now - t0, state.frames)
        interval[:] = [now, state.frames, state.updates]
        state.last_log = state.frames

    def sync_prior() -> None:
        """The warm start's weight (``shaping.prior_fade``) and the potentials' scale (``shaping.scale_fade``) at
        this frame count: functions of the counters, so checkpoints carry nothing for them."""
        if algo.q_prior is not None:
            algo.q_prior.at_frames(state.frames)
        for fade in schedules:
            fade.at_frames(state.frames)

    def learn(n_new: int) -> None:
        """``utd_ratio`` updates per new frame, once the random frames are in and a batch can be drawn."""
        if state.frames < a.init_random_frames or len(rb) < a.batch_size:
            return
        state.update_credit += n_new * float(a.utd_ratio)
        k = int(state.update_credit)
        state.update_credit -= k
        demo_rb = state.demo_rb
        extra = None
        if demo_rb is not None and float(a.get("bc_weight", 0.0)) > 0:
            n_demo, weight = demo_rb.batch_size, float(a.bc_weight)  # the demonstrations are the last rows
            extra = {"loss_bc": lambda b: weight * behaviour_cloning_loss(algo, b[-n_demo:])}
        for _ in range(k):
            if lean is not None and demo_rb is None:
                sample = lean().to(device)  # the storage is on the device already: no transfer
            elif demo_rb is None:
                sample = rb.sample().to(device)  # the replay-buffer transform (shaping on sample) runs here
            else:  # a fixed share of every batch from the demonstrations (blend_rl.neural.demo_replay)
                online = select_loss_keys(rb.sample()).to(device)  # make_replay_buffer left room for the demos
                sample = torch.cat([online, select_loss_keys(demo_rb.sample()).to(device)])
            if RAW_REWARD_KEY in sample.get("next").keys():
                stats.add(
                    TensorDict(
                        {
                            "shaping_reward_raw": sample.get(("next", RAW_REWARD_KEY)).mean(),
                            "shaping_reward": sample.get(("next", "reward")).mean(),
                        },
                        [],
                    )
                )
            out = update_step(sample, state.frames, extra)
            state.updates += 1
            stats.add(out)
            if on_update is not None:
                on_update(state, out)
        if multi and k:
            collector.update_policy_weights_()  # worker processes act with copies of the policy

    with Preemption() as preemption:
        sync_prior()
        if pretrain_rb is not None and state.frames == 0 and state.pretrained < int(a.pretrain_updates):
            pretrain(
                state,
                pretrain_rb,
                int(a.pretrain_updates),
                batch_size=int(a.batch_size),
                device=device,
                grad_clip=a.grad_clip,
                logger=logger,
                log_every=int(a.get("pretrain_log_every", 1000)),
                checkpoint=checkpoint_now,
                checkpoint_every=int(cfg.checkpoint.get("pretrain_every", 0)),
                stop=lambda: preemption.requested,
                progress=bool(cfg.get("progress", False)),
            )
        # frames/s and updates/s of this session count the online phase only (pre-training has its own scalars)
        session = (state.frames, state.updates, time.perf_counter())
        interval = [session[2], state.frames, state.updates]  # start of the current logging interval
        if state.last_eval < 0 and not preemption.requested:
            run_eval()  # the untrained policy: every curve starts at frame 0
        if state.frames < a.frames and not preemption.requested:
            for batch in collector:
                state.frames += batch.numel()
                sync_prior()
                for ep in tracker.add(batch):
                    state.episodes += 1
                    for key, value in ep.items():
                        logger.scalar(f"train/episode_{key}", value, state.frames)
                rb.extend(batch.reshape(-1))
                if bar is not None:
                    bar.update(batch.numel())
                learn(batch.numel())
                if state.frames - state.last_log >= a.log_every:
                    log_interval()
                if state.frames - state.last_eval >= a.eval_every or state.frames >= a.frames:
                    run_eval()
                if preemption.requested or state.frames >= a.frames:
                    break
                if checkpointer.due(state.frames, state.last_checkpoint):
                    checkpoint_now()
        state.elapsed_s += time.perf_counter() - t0
        checkpointer.save(state)  # at the end, and on SIGTERM: what resume continues from
    wall = max(time.perf_counter() - session[2], 1e-9)
    return TrainResult(
        status="completed" if state.frames >= a.frames else "preempted",
        frames_per_s=(state.frames - session[0]) / wall,
        updates_per_s=(state.updates - session[1]) / wall,
        checkpoint=str(checkpointer.last_path) if checkpointer.last_path else None,
    )
