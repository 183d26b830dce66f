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

import math
import signal
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch
from omegaconf import DictConfig
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.data import LazyTensorStorage, RandomSampler, TensorDictReplayBuffer
from torchrl.envs import EnvBase, Transform
from torchrl.envs.utils import ExplorationType, set_exploration_type

from blend_rl.neural.checkpoint import Checkpointer, capture_rng, restore_rng
from blend_rl.neural.demo_replay import LOSS_KEYS, behaviour_cloning_loss, online_batch_size, select_loss_keys
from blend_rl.neural.envs import RAW_REWARD_KEY, TERMS_KEY, env_factory, time_limit
from blend_rl.neural.losses import Algorithm
from blend_rl.run_folder import end_unscoped_stop, note_stop, stop_requested


class NonFiniteLossError(ValueError):
    """A loss term became NaN or infinite; the run stops before applying that update."""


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


# ------------------------------------------------------------------------------------------------- factories


def make_replay_buffer(
    algo_cfg: DictConfig, transform: Transform | None = None, device: str | torch.device = "cpu"
) -> TensorDictReplayBuffer:
    """Uniform replay on ``LazyTensorStorage`` of ``min(buffer_size, frames)`` transitions on ``device``.

    On a GPU the storage lives there: each collected batch crosses once (``extend``), and sampled batches and the
    replay-buffer transform (shaping on sample) stay on the device, with no transfer per update.
    """
    if algo_cfg.buffer_size < algo_cfg.batch_size:
        raise ValueError(
            f"algo.buffer_size={algo_cfg.buffer_size} is smaller than algo.batch_size={algo_cfg.batch_size}"
        )
    capacity = int(min(algo_cfg.buffer_size, max(algo_cfg.frames, algo_cfg.batch_size)))
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(capacity, device=torch.device(device)),
        sampler=RandomSampler(),
        batch_size=online_batch_size(algo_cfg),
        transform=transform,
    )


class LeanSampler:
    """``rb.sample()`` for the keys the loss reads, into preallocated batch tensors.

    The same indices as ``rb.sample()`` (``storage._rand_given_ndim``: ``torch.randint`` on the storage's generator
    and device), gathered by one ``index_select(out=...)`` per key (the loss keys, and the raw reward of env-side
    shaping when the storage holds it) into a batch tensordict built once; no tensordict indexing of every stored
    key, no sampler / transform machinery per update. Only for a plain uniform buffer: a replay-buffer transform
    (``shaping.where=replay``) or demonstrations take ``rb.sample()``. The batch is overwritten by the next call
    (the loop is done with it by then: its update has run backward).
    """

    def __init__(self, rb: TensorDictReplayBuffer):
        self.rb, self.n = rb, int(rb._batch_size)
        self._storage = None  # the storage's tensordict the gathers read from (a restored buffer may replace it)

    @staticmethod
    def applies(rb: TensorDictReplayBuffer) -> bool:
        return (
            isinstance(rb.storage, LazyTensorStorage)
            and isinstance(rb.sampler, RandomSampler)
            and len(rb._transform) == 0
            and rb._batch_size is not None
        )

    def _build(self, stored: TensorDictBase) -> None:
        keys = list(LOSS_KEYS) + ([("next", RAW_REWARD_KEY)] if RAW_REWARD_KEY in stored.get("next").keys() else [])
        self._pairs = [(stored.get(k), k) for k in keys]
        self.batch = TensorDict(
            {k: torch.empty((self.n, *src.shape[1:]), dtype=src.dtype, device=src.device) for src, k in self._pairs},
            [self.n],
            device=stored.device,
        )
        self._pairs = [(src, self.batch.get(k)) for src, k in self._pairs]
        self._storage = stored

    def __call__(self) -> TensorDictBase:
        storage = self.rb.storage
        if storage._storage is not self._storage:
            self._build(storage._storage)
        idx = storage._rand_given_ndim(self.n)
        for src, dst in self._pairs:
            torch.index_select(src, 0, idx, out=dst)
        return self.batch


def make_collector(cfg: DictConfig, policy, *, transforms: list[Transform] | None, frames_done: int, seed: int):
    """TorchRL ``Collector`` (or ``MultiSyncCollector`` for ``collector.num_workers > 1``, or
    ``DistributedSyncCollector`` for ``collector.backend=distributed``) on the training env, endless.

    Worker ``i`` steps ``make_env(cfg.env)`` seeded with ``seed + i`` at construction, before the collector's first
    reset (so even the first episode's start state is reproducible), with the shaping ``transforms`` appended.
    Uniformly random actions for the first ``algo.init_random_frames`` frames of the run (rounded up to a multiple
    of ``frames_per_batch``; a resumed run only draws what is left of them).
    """
    c = cfg.collector
    if c.num_workers < 1 or c.frames_per_batch < 1:
        raise ValueError(
            f"collector.num_workers and collector.frames_per_batch must be >= 1 (got {c.num_workers}, "
            f"{c.frames_per_batch})"
        )
    if c.frames_per_batch % c.num_workers:
        raise ValueError(
            f"collector.frames_per_batch={c.frames_per_batch} must be a multiple of "
            f"collector.num_workers={c.num_workers}"
        )
    backend = c.get("backend", "local")
    if backend not in COLLECTOR_BACKENDS:
        raise ValueError(
            f"collector.backend={backend!r}; choose one of {list(COLLECTOR_BACKENDS)} (local: in this "
            f"process or MultiSyncCollector workers; distributed: TorchRL's DistributedSyncCollector)"
        )
    env_fns = [env_factory(cfg.env, seed=seed + i, transforms=transforms) for i in range(int(c.num_workers))]
    kwargs = dict(
        frames_per_batch=int(c.frames_per_batch),
        total_frames=-1,
        init_random_frames=random_frames_left(cfg, frames_done),
        exploration_type=ExplorationType.RANDOM,
        policy_device=cfg.device,
        env_device="cpu",
        storing_device="cpu",
        auto_register_policy_transforms=False,
    )
    if backend == "distributed":
        return _distributed_collector(cfg, policy, env_fns, kwargs, frames_done)
    if backend == "ray":
        return _ray_collector(cfg, policy, env_fns, kwargs, frames_done)
    if len(env_fns) == 1:
        return Collector(env_fns[0](), policy, **kwargs)
    return MultiSyncCollector(env_fns, policy, **kwargs)


COLLECTOR_BACKENDS = ("local", "distributed", "ray")
DISTRIBUTED_LAUNCHERS = ("mp", "submitit")


def _distributed_collector(cfg: DictConfig, policy, env_fns, kwargs: dict, frames_done: int):
    """TorchRL's ``DistributedSyncCollector``: one collector node per worker, joined over ``torch.distributed``.

    ``collector.launcher=mp`` starts the nodes as local processes; ``submitit`` submits them as Slurm jobs
    (``collector.slurm`` holds the submitit parameters, e.g. ``{partition: cpu, timeout_min: 60}``). Gloo carries
    the batches to this process and the policy's weights to the nodes after every batch (the nodes collect one
    batch ahead, so a batch may mix the last two policies: harmless for an off-policy learner). Unlike the local
    collectors it needs a finite frame budget, which is what is left of ``algo.frames``.
    """
    from torchrl.collectors.distributed import DistributedSyncCollector

    c = cfg.collector
    if c.launcher not in DISTRIBUTED_LAUNCHERS:
        raise ValueError(f"collector.launcher={c.launcher!r}; choose one of {list(DISTRIBUTED_LAUNCHERS)}")
    fpb = int(c.frames_per_batch)
    left = max(fpb, int(math.ceil((int(cfg.algo.frames) - int(frames_done)) / fpb)) * fpb)
    port = c.get("tcp_port") or _free_port()  # a free one per run, so that parallel sweep jobs do not collide
    kwargs = {**kwargs, "total_frames": left}
    collector_kwargs = {"auto_register_policy_transforms": kwargs.pop("auto_register_policy_transforms")}
    return DistributedSyncCollector(
        env_fns,
        policy,
        **kwargs,
        collector_kwargs=collector_kwargs,
        launcher=str(c.launcher),
        tcp_port=str(port),
        backend="gloo",
        slurm_kwargs=dict(c.get("slurm") or {}) or None,
    )


def _ray_collector(cfg: DictConfig, policy, env_fns, kwargs: dict, frames_done: int):
    """TorchRL's ``RayCollector``: one remote collector (an env and a copy of the policy) per worker, as Ray actors.

    ``collector.ray`` holds ``ray.init`` arguments (``{}``: a local instance of this machine, or the cluster in
    ``RAY_ADDRESS``; ``{address: auto}``: the cluster this node belongs to; when a Ray launcher job runs this
    process, Ray is initialised already and the collectors join that cluster). Each remote collector takes one CPU.
    The policy's weights go to the remote collectors after every batch (``update_after_each_batch``), so they act
    at most one batch behind the learner (harmless off-policy). Like the distributed collector it needs a finite
    frame budget (its iterator stops at ``total_frames``; -1 would yield nothing): what is left of ``algo.frames``.
    Needs the cluster extra (``ray``).
    """
    try:
        import ray  # noqa: F401
        from torchrl.collectors.distributed import RayCollector
    except ImportError as exc:
        raise ValueError(f'collector.backend=ray needs Ray: pip install -e ".[cluster]" ({exc})') from exc
    c = cfg.collector
    if torch.device(cfg.device).type != "cpu":
        raise ValueError(
            f"collector.backend=ray runs CPU copies of the policy on its workers; use device=cpu "
            f"(got device={cfg.device})"
        )
    n = int(c.num_workers)
    init = dict(c.get("ray") or {})
    fpb = int(c.frames_per_batch)
    left = max(fpb, int(math.ceil((int(cfg.algo.frames) - int(frames_done)) / fpb)) * fpb)
    collector = RayCollector(
        env_fns,
        policy,
        frames_per_batch=fpb,
        total_frames=left,
        init_random_frames=kwargs["init_random_frames"],
        exploration_type=kwargs["exploration_type"],
        env_device="cpu",
        storing_device="cpu",
        policy_device="cpu",
        collector_kwargs={"auto_register_policy_transforms": False},
        ray_init_config=init or None,
        remote_configs={"num_cpus": 1, "num_gpus": 0},
        num_collectors=n,
        sync=True,
        update_after_each_batch=True,
    )
    collector.update_policy_weights_(policy)  # the remote copies start from the learner's weights
    return collector


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("", 0))
        return int(sock.getsockname()[1])


def random_frames_left(cfg: DictConfig, frames_done: int) -> int:
    fpb = int(cfg.collector.frames_per_batch)
    left = max(0, int(cfg.algo.init_random_frames) - int(frames_done))
    return int(math.ceil(left / fpb) * fpb)


# ------------------------------------------------------------------------------------------------ one update


def update(
    algo: Algorithm,
    batch: TensorDictBase,
    *,
    grad_clip: float | None,
    frames: int,
    extra: dict[str, Callable[[TensorDictBase], torch.Tensor]] | None = None,
    terms: Sequence[str] | None = None,
    loss: Callable[[TensorDictBase], TensorDictBase] | None = None,
) -> TensorDictBase:
    """One gradient step on the sum of the ``loss_*`` terms, then the target-network update.

    ``extra``: additional loss terms ``{name: fn(batch) -> scalar}`` (e.g. ``loss_bc``, behaviour cloning on the
    demonstration rows), added to the loss module's outputs before the sum. ``terms``: sum only these (e.g. the
    demonstration pre-training's ``loss_qvalue`` + ``loss_bc``); default every ``loss_*`` output. ``loss``: computes
    the terms instead of ``algo.loss`` (e.g. ``LeanSACLoss.critic_loss``, which skips the actor loss nobody sums).

    Raises:
        NonFiniteLossError: before touching any weight, naming the term and the frame.
    """
    out = (algo.loss if loss is None else loss)(batch)
    for name, fn in (extra or {}).items():
        out.set(name, fn(batch))
    terms = [k for k in out.keys() if k.startswith("loss_")] if terms is None else list(terms)
    total = sum(out.get(k) for k in terms)
    if not bool(torch.isfinite(total)):
        bad = [f"{k}={out.get(k).item():g}" for k in terms if not bool(torch.isfinite(out.get(k)))]
        raise NonFiniteLossError(
            f"non-finite loss at frame {frames}: {', '.join(bad) or f'sum={total.item():g}'}. The run stopped before "
            f"applying this update; the last good checkpoint in <run>/checkpoints/ is kept. Lower the learning "
            f"rates, set algo.grad_clip, or check the env's rewards."
        )
    for opt in algo.optimizers.values():
        opt.zero_grad(set_to_none=True)
    total.backward()
    for opt in algo.optimizers.values():
        if grad_clip is not None:
            torch.nn.utils.clip_grad_norm_([p for g in opt.param_groups for p in g["params"]], float(grad_clip))
        opt.step()
    algo.target_updater.step()
    return out.detach()


def graph_update(algo: Algorithm, *, grad_clip: float | None, loss=None) -> Callable[[TensorDictBase], TensorDictBase]:
    """The update :func:`update` does (sum of the ``loss_*`` terms, one backward, every optimiser, the target
    update) as one function of the batch with no host synchronisation inside, which ``algo.cudagraphs`` captures;
    the finite-loss check is the caller's, on its output."""

    def step(batch: TensorDictBase) -> TensorDictBase:
        out = (algo.loss if loss is None else loss)(batch)
        total = sum(out.get(k) for k in out.keys() if k.startswith("loss_"))
        for opt in algo.optimizers.values():
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in algo.optimizers.values():
            if grad_clip is not None:
                torch.nn.utils.clip_grad_norm_([p for g in opt.param_groups for p in g["params"]], float(grad_clip))
            opt.step()
        algo.target_updater.step()
        return out.detach()

    return step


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


def check_finite(out: TensorDictBase, frames: int, *, applied: bool = False) -> None:
    """Raise :class:`NonFiniteLossError` naming the non-finite ``loss_*`` terms of ``out``."""
    bad = [
        f"{k}={out.get(k).item():g}"
        for k in out.keys()
        if k.startswith("loss_") and not bool(torch.isfinite(out.get(k)))
    ]
    if bad:
        when = "after applying this update (algo.cudagraphs)" if applied else "before applying this update"
        raise NonFiniteLossError(
            f"non-finite loss at frame {frames}: {', '.join(bad)}. The run stopped {when}; the last good checkpoint "
            f"in <run>/checkpoints/ is kept. Lower the learning rates, set algo.grad_clip, or check the env's rewards."
        )


# -------------------------------------------------------------------------------------------------- evaluation


def on_env_device(policy, env: EnvBase):
    """``policy`` as the CPU env's rollout needs it: as it is when both share a device, else a wrapper that moves
    each step's tensordict to the policy's device and the result back (one transfer each way per step)."""
    param = next(iter(policy.parameters()), None) if hasattr(policy, "parameters") else None
    if param is None or param.device == env.device:
        return policy
    device, env_device = param.device, env.device
    return lambda td: policy(td.to(device)).to(env_device)


@torch.no_grad()
def evaluate(policy, env: EnvBase, episodes: int) -> dict:
    """Mean return, full-reward return (sum of all terms) and length of ``episodes`` deterministic episodes."""
    limit = time_limit(env)
    policy = on_env_device(policy, env)
    returns, full, lengths = [], [], []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(int(episodes)):
            td = env.rollout(limit, policy, break_when_any_done=True)
            nxt = td.get("next")
            returns.append(float(nxt.get("reward").sum()))
            terms = nxt.get(TERMS_KEY, None)
            full.append(
                float(sum(v.sum() for v in terms.values())) if terms is not None and len(terms.keys()) else returns[-1]
            )
            lengths.append(int(td.shape[-1]))
    n = max(len(returns), 1)
    return {"return": sum(returns) / n, "return_full": sum(full) / n, "length": sum(lengths) / n}


# ------------------------------------------------------------------------------------------- episode statistics


class EpisodeTracker:
    """Running returns of the episodes in flight in the collector's envs; reports each one that finishes.

    Returns are of the reward the learner trains on before any shaping (``reward_raw`` when a collector-side
    shaping transform kept it), plus the full env reward (sum of all terms) and, when shaped, the shaped return.
    """

    def __init__(self):
        self.running: dict[int, list[float]] = {}

    def add(self, batch: TensorDictBase) -> list[dict]:
        rows = batch if batch.ndim == 2 else batch.unsqueeze(0)
        nxt = rows.get("next")
        shaped = nxt.get(RAW_REWARD_KEY, None) is not None
        raw = (nxt.get(RAW_REWARD_KEY) if shaped else nxt.get("reward")).reshape(rows.shape).tolist()
        rew = nxt.get("reward").reshape(rows.shape).tolist()
        terms = nxt.get(TERMS_KEY, None)
        full = (
            sum(v for v in terms.values()).reshape(rows.shape).tolist()
            if terms is not None and len(terms.keys())
            else raw
        )
        done = nxt.get("done").reshape(rows.shape).tolist()
        finished = []
        for i in range(rows.shape[0]):
            acc = self.running.setdefault(i, [0.0, 0.0, 0.0, 0])
            for r, f, s, d in zip(raw[i], full[i], rew[i], done[i], strict=True):
                acc[0] += r
                acc[1] += f
                acc[2] += s
                acc[3] += 1
                if d:
                    ep = {"return": acc[0], "return_full": acc[1], "length": acc[3]}
                    if shaped:
                        ep["return_shaped"] = acc[2]
                    finished.append(ep)
                    acc[:] = [0.0, 0.0, 0.0, 0]
        return finished


class LossStats:
    """Means of the loss module's scalar outputs over a logging interval."""

    def __init__(self):
        self.outputs: list[TensorDictBase] = []  # kept as they come (one list append per update), read at pop()

    def add(self, out: TensorDictBase) -> None:
        self.outputs.append(out)

    def pop(self) -> dict[str, float]:
        values: dict[str, list[torch.Tensor]] = {}
        for out in self.outputs:
            for k, v in out.items():
                if isinstance(v, torch.Tensor) and v.numel() == 1:
                    values.setdefault(k, []).append(v.reshape(()))
        self.outputs = []
        return {k: float(torch.stack(v).float().mean()) for k, v in values.items() if v}


# ----------------------------------------------------------------------------------------------------- SIGTERM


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
    """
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
        logger.scalar("train/buffer_size", len(rb), state.frames)
        logger.scalar("time/frames_per_s", (state.frames - interval[1]) / (now - interval[0]), state.frames)
        logger.scalar("time/updates_per_s", (state.updates - interval[2]) / (now - interval[0]), state.frames)
        logger.scalar("time/elapsed_s", state.elapsed_s + now - t0, state.frames)
        interval[:] = [now, state.frames, state.updates]
        state.last_log = state.frames

    def sync_prior() -> None:
        """The warm start's weight at this frame count (``shaping.prior_fade``): a function of the counters, so
        checkpoints carry nothing for it."""
        if algo.q_prior is not None:
            algo.q_prior.at_frames(state.frames)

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
