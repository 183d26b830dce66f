"""Demonstrations in the off-policy loop: replayed through the run's own env, pre-training, mixed replay.

``algo.demos=<file>`` (drum kit: :mod:`blend_rl.drum.planner_demos`) makes a run

1. replay every demonstration's actions through the run's *training* env (same transform stack, same sub-reward,
   same env-side shaping, applied to the replayed transitions in batched passes), so the stored transitions carry
   the run's own observations and rewards, into a second replay buffer that is never overwritten;
2. before the first frame, do ``algo.pretrain_updates`` updates on demonstration batches (:func:`pretrain`, run by
   the loop, with a checkpoint every ``checkpoint.pretrain_every`` updates): the critic's ordinary SAC loss (it
   learns the demonstrated behaviour's soft Q-values) and, for the actor, behaviour cloning (negative
   log-likelihood of the demonstrated action under the TanhNormal policy) instead of the SAC actor loss, which
   needs a trained critic;
3. draw ``algo.demo_ratio`` of every online batch from it, the rest from the ordinary buffer (the symmetric
   sampling of RLPD, Ball et al. 2023, with a configurable share); with ``algo.bc_weight > 0`` the actor also keeps
   a behaviour-cloning term on those rows (``loss_bc``, as in Nair et al. 2018), so that a critic still learning
   cannot pull it far from the demonstrations.

Only the loss's keys are kept from both buffers, so the two kinds of batches concatenate. A resumed run rebuilds
the demonstration buffer (deterministic) and does only the pre-training updates it had not done: from a checkpoint
written during pre-training it continues exactly where that one stopped (same weights as an uninterrupted run).
"""

from __future__ import annotations

import time
import warnings
from typing import Callable

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, RandomSampler, TensorDictReplayBuffer

from blend_rl.neural.envs import RAW_REWARD_KEY
from blend_rl.shaping.transform import ValueShaping

#: What the losses (and the shaping statistics) read from a transition.
LOSS_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"), ("next", "terminated"),
             ("next", "done"))


#: Demonstration transitions per batched shaping pass (its memory: the critics' activations of
#: ``2 x n_samples x sub-policies x Q-nets`` rows per transition, ~0.5 GB at 4096 for two 2x256 SAC sub-policies).
SHAPING_CHUNK = 4096


def online_batch_size(algo_cfg: DictConfig) -> int:
    """Transitions per update drawn from the online buffer: all of ``batch_size`` unless demonstrations take a share."""
    batch = int(algo_cfg.batch_size)
    if not algo_cfg.get("demos"):
        return batch
    ratio = float(algo_cfg.demo_ratio)
    demo = int(round(batch * ratio))
    if not 0.0 <= ratio < 1.0 or demo >= batch:
        raise ValueError(f"algo.demo_ratio={ratio} must be in [0, 1) and leave online data in a batch of {batch}")
    return batch - demo


def select_loss_keys(batch: TensorDictBase) -> TensorDictBase:
    keys = list(LOSS_KEYS)
    if RAW_REWARD_KEY in batch.get("next").keys():
        keys.append(("next", RAW_REWARD_KEY))
    return batch.select(*keys)


class _Replay:
    """A TorchRL-callable policy that plays a fixed action sequence, one action per call."""

    def __init__(self, actions: torch.Tensor):
        self.actions, self.k = actions, 0

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td.set("action", self.actions[min(self.k, len(self.actions) - 1)].clone())
        self.k += 1
        return td


def demo_buffer(cfg: DictConfig, *, transforms=None, rb_transform=None) -> TensorDictReplayBuffer:
    """The demonstrations of ``cfg.algo.demos`` replayed through the training env, in a replay buffer of their own."""
    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.planner_demos import DemoError, load_demos
    from blend_rl.neural.envs import make_env

    if cfg.env.kind != "drumkit":
        raise ValueError(f"algo.demos is available for env=drumkit (planner demonstrations); env.kind is "
                         f"{cfg.env.kind!r}: set algo.demos=null")
    if rb_transform is not None:
        raise ValueError("algo.demos with shaping.where=replay is not supported (the demonstration buffer would need "
                         "its own copy of the shaping transform); use shaping.where=env or algo.demos=null")
    try:
        demos = load_demos(cfg.algo.demos, drumkit_options(cfg.env))
    except DemoError as exc:
        raise ValueError(str(exc)) from exc
    pads = demos["meta"]["pads"]
    limit = cfg.algo.get("demo_limit")
    if limit is not None and int(limit) < 1:
        raise ValueError(f"algo.demo_limit={limit}: use a positive number of demonstrations, or null for all")
    pairs = list(zip(demos["scores"], demos["actions"], strict=True))[: None if limit is None else int(limit)]
    # Env-side value shaping last in the stack is a function of (s, a, s', r, terminated) only: replay without it
    # and shape the transitions in batched passes (the same numbers up to float summation order). Per step it cost
    # ~1.9 ms, ~2.7 min of start-up for the 87 k transitions of the drum demonstrations (two sub-policies).
    transforms = list(transforms or [])
    shaping = transforms.pop() if transforms and isinstance(transforms[-1], ValueShaping) else None
    rows = []
    for i, (score, actions) in enumerate(pairs):
        notes = [[float(t), pads[int(p)], int(v)] for t, p, v in score]
        env = make_env(cfg.env, seed=int(cfg.seed) + 50_000 + i, transforms=transforms or None,
                       options={"score": notes})
        try:
            acts = torch.as_tensor(actions, dtype=torch.float32)
            td = env.rollout(len(acts), _Replay(acts), break_when_any_done=True)
        finally:
            env.close()
        if td.shape[-1] != len(acts):
            raise ValueError(f"demonstration {i} of {demos['path']} has {len(acts)} actions but its episode lasted "
                             f"{td.shape[-1]} steps: the file was planned for other timing settings; remake it with "
                             f"`python -m blend_rl.drum.planner_demos --out {cfg.algo.demos}`")
        rows.append(select_loss_keys(td))
    data = torch.cat(rows)
    if shaping is not None:  # ValueShaping.forward (the replay-side path): keeps the raw reward as RAW_REWARD_KEY
        # in chunks: the 87 k drum demonstration transitions at once would hold ~9 GB of critic activations
        data = torch.cat([select_loss_keys(shaping(chunk)) for chunk in data.split(SHAPING_CHUNK)])
    share = int(cfg.algo.batch_size) - online_batch_size(cfg.algo)
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(data.shape[0]), sampler=RandomSampler(),
                                batch_size=max(1, share))
    rb.extend(data)
    return rb


def behaviour_cloning_loss(algo, batch: TensorDictBase, clip: float = 0.999) -> torch.Tensor:
    """``-mean log pi(a_demo | s)`` of the TanhNormal actor (actions clipped inside the open box).

    Reads ``LeanSACLoss.log_prob``: the actor's own distribution on plain tensors (demonstrations exist for the drum
    kit only, whose continuous actions take ``algo=sac``); ~0.6 ms less per update than ``actor.get_dist``."""
    action = batch.get("action").clamp(-clip, clip)
    return -algo.loss.log_prob(batch.get("observation"), action).mean()


def pretrain(state, demo_rb: TensorDictReplayBuffer, total: int, *, batch_size: int, device,
             grad_clip: float | None = None, logger=None, log_every: int = 1000,
             checkpoint: Callable[[], None] | None = None, checkpoint_every: int = 0,
             stop: Callable[[], bool] | None = None, progress: bool = False) -> None:
    """Pre-training updates on demonstration batches, from ``state.pretrained`` up to ``total``.

    Each one is an ordinary :func:`blend_rl.neural.loop.update` on ``loss_qvalue`` (the critic's SAC loss, computed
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

    from blend_rl.neural.loop import LossStats, update

    algo = state.algo
    if "critic" not in algo.optimizers or "actor" not in algo.optimizers:
        raise ValueError("algo.pretrain_updates needs an actor-critic algorithm (algo=sac)")
    if log_every < 1:
        raise ValueError(f"algo.pretrain_log_every={log_every} must be >= 1")
    t0 = time.perf_counter()
    stats, window = LossStats(), [t0, state.pretrained]  # the current logging interval: its means, start, updates
    extra = {"loss_bc": lambda b: behaviour_cloning_loss(algo, b)}
    bar = tqdm(total=int(total), initial=state.pretrained, unit="update", desc="pre-training", disable=not progress,
               dynamic_ncols=True, leave=False)
    try:
        while state.pretrained < total and not (stop is not None and stop()):
            with warnings.catch_warnings():  # the buffer's batch size is the online share; here it is the whole batch
                warnings.filterwarnings("ignore", message="Got conflicting batch_sizes")
                batch = demo_rb.sample(batch_size).to(device)
            out = update(algo, batch, grad_clip=grad_clip, frames=0, extra=extra, terms=("loss_qvalue", "loss_bc"),
                         loss=algo.loss.critic_loss)  # not forward: its actor loss would be dropped
            state.pretrained += 1
            bar.update(1)
            stats.add(out.select("loss_bc", "loss_qvalue"))
            if logger is not None and (state.pretrained % log_every == 0 or state.pretrained == total):
                now, means = time.perf_counter(), stats.pop()
                logger.scalar("pretrain/bc", means["loss_bc"], state.pretrained)
                logger.scalar("pretrain/loss_qvalue", means["loss_qvalue"], state.pretrained)
                logger.scalar("pretrain/updates_per_s", (state.pretrained - window[1]) / max(now - window[0], 1e-9),
                              state.pretrained)
                window[:] = [now, state.pretrained]
            if checkpoint is not None and checkpoint_every > 0 and state.pretrained % checkpoint_every == 0 \
                    and state.pretrained < total:
                checkpoint()
    finally:
        bar.close()
        state.pretrain_s += time.perf_counter() - t0
    if logger is not None and state.pretrained >= total:
        logger.scalar("time/pretrain_s", state.pretrain_s, 0)
