"""Demonstrations in the off-policy loop: replayed through the run's own env, pre-training, mixed replay.

``algo.demos=<file>`` (read by the env's task, :mod:`blend_rl.neural.task`; drum kit: the planner's) makes a run

1. replay every demonstration's actions through the run's *training* env (same transform stack, same sub-reward,
   same env-side shaping, applied to the replayed transitions in batched passes), so the stored transitions carry
   the run's own observations and rewards, into a second replay buffer that is never overwritten;
2. before the first frame, do ``algo.pretrain_updates`` updates on demonstration batches
   (:func:`blend_rl.neural.loop.pretrain`, run by the loop, with a checkpoint every ``checkpoint.pretrain_every``
   updates): the critic's ordinary SAC loss (it learns the demonstrated behaviour's soft Q-values) and, for the
   actor, behaviour cloning (negative log-likelihood of the demonstrated action under the TanhNormal policy) instead
   of the SAC actor loss, which needs a trained critic;
3. draw ``algo.demo_ratio`` of every online batch from it, the rest from the ordinary buffer (the symmetric
   sampling of RLPD, Ball et al. 2023, with a configurable share); with ``algo.bc_weight > 0`` the actor also keeps
   a behaviour-cloning term on those rows (``loss_bc``, as in Nair et al. 2018), so that a critic still learning
   cannot pull it far from the demonstrations.

Only the loss's keys are kept from both buffers, so the two kinds of batches concatenate. A resumed run rebuilds
the demonstration buffer (deterministic) and does only the pre-training updates it had not done: from a checkpoint
written during pre-training it continues exactly where that one stopped (same weights as an uninterrupted run).
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, RandomSampler, TensorDictReplayBuffer

from blend_rl.neural.envs import RAW_REWARD_KEY
from blend_rl.shaping.transform import SCALE_KEY, TERM_KEY, FadeOnSample, ValueShaping

#: What the losses (and the shaping statistics) read from a transition.
LOSS_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "terminated"),
    ("next", "done"),
)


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


def shaping_keys(nxt: TensorDictBase) -> list:
    """The ``("next", ...)`` keys of env-side shaping that a stored transition keeps beside :data:`LOSS_KEYS`: the
    raw reward (logged), and with a fade the potential term and its scale (:class:`FadeOnSample` rescales them)."""
    keys = nxt.keys(include_nested=True)
    found = [RAW_REWARD_KEY] if RAW_REWARD_KEY in keys else []
    if SCALE_KEY in keys:
        found += [TERM_KEY, SCALE_KEY]
    return [("next", k) for k in found]


def select_loss_keys(batch: TensorDictBase) -> TensorDictBase:
    return batch.select(*LOSS_KEYS, *shaping_keys(batch.get("next")))


class _Replay:
    """A TorchRL-callable policy that plays a fixed action sequence, one action per call."""

    def __init__(self, actions: torch.Tensor):
        self.actions, self.k = actions, 0

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td.set("action", self.actions[min(self.k, len(self.actions) - 1)].clone())
        self.k += 1
        return td


def demo_buffer(cfg: DictConfig, *, transforms=None, rb_transform=None) -> TensorDictReplayBuffer:
    """The demonstrations of ``cfg.algo.demos`` (the task's, :mod:`blend_rl.neural.task`) replayed through the
    training env, in a replay buffer of their own."""
    from blend_rl.neural.envs import make_env
    from blend_rl.neural.task import get_task, registered_tasks

    task = get_task(cfg.env.kind) if cfg.env.kind not in ("gym", "taxi_onehot") else None
    if task is None or task.demonstrations is None:
        kinds = [k for k in registered_tasks() if get_task(k).demonstrations is not None]
        raise ValueError(
            f"algo.demos is available for env={' or env='.join(kinds)} (planner demonstrations); "
            f"env.kind is {cfg.env.kind!r}: set algo.demos=null"
        )
    if rb_transform is not None and not isinstance(rb_transform, FadeOnSample):
        raise ValueError(
            "algo.demos with shaping.where=replay is not supported (the demonstration buffer would need "
            "its own copy of the shaping transform); use shaping.where=env or algo.demos=null"
        )
    demos = task.demonstrations(cfg)
    limit = cfg.algo.get("demo_limit")
    if limit is not None and int(limit) < 1:
        raise ValueError(f"algo.demo_limit={limit}: use a positive number of demonstrations, or null for all")
    pairs = list(demos.episodes)[: None if limit is None else int(limit)]
    # Env-side value shaping last in the stack is a function of (s, a, s', r, terminated) only: replay without it
    # and shape the transitions in batched passes (the same numbers up to float summation order). Per step it cost
    # ~1.9 ms, ~2.7 min of start-up for the 87 k transitions of the drum demonstrations (two sub-policies).
    transforms = list(transforms or [])
    shaping = transforms.pop() if transforms and isinstance(transforms[-1], ValueShaping) else None
    rows = []
    for i, (options, actions) in enumerate(pairs):
        env = make_env(cfg.env, seed=int(cfg.seed) + 50_000 + i, transforms=transforms or None, options=options)
        try:
            acts = torch.as_tensor(actions, dtype=torch.float32)
            td = env.rollout(len(acts), _Replay(acts), break_when_any_done=True)
        finally:
            env.close()
        if td.shape[-1] != len(acts):
            raise ValueError(
                f"demonstration {i} of {demos.source} has {len(acts)} actions but its episode lasted "
                f"{td.shape[-1]} steps: the file was planned for other timing settings; remake it with "
                f"`{demos.remake}`"
            )
        rows.append(select_loss_keys(td))
    data = torch.cat(rows)
    if shaping is not None:  # ValueShaping.forward (the replay-side path): keeps the raw reward as RAW_REWARD_KEY
        # in chunks: the 87 k drum demonstration transitions at once would hold ~9 GB of critic activations
        data = torch.cat([select_loss_keys(shaping(chunk)) for chunk in data.split(SHAPING_CHUNK)])
    share = int(cfg.algo.batch_size) - online_batch_size(cfg.algo)
    rb = TensorDictReplayBuffer(
        storage=LazyTensorStorage(data.shape[0]),
        sampler=RandomSampler(),
        batch_size=max(1, share),
        transform=rb_transform,  # an env-side fade: the demonstrations' terms are rescaled like the online ones
    )
    rb.extend(data)
    return rb


def behaviour_cloning_loss(algo, batch: TensorDictBase, clip: float = 0.999) -> torch.Tensor:
    """``-mean log pi(a_demo | s)`` of the TanhNormal actor (actions clipped inside the open box).

    Reads ``LeanSACLoss.log_prob``: the actor's own distribution on plain tensors (demonstrations exist for the drum
    kit only, whose continuous actions take ``algo=sac``); ~0.6 ms less per update than ``actor.get_dist``."""
    action = batch.get("action").clamp(-clip, clip)
    return -algo.loss.log_prob(batch.get("observation"), action).mean()
