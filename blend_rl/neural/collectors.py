"""The loop's collectors: :func:`make_collector` builds the TorchRL collector of the training env for
``collector.backend`` (local ``Collector`` / ``MultiSyncCollector``, ``distributed``: ``DistributedSyncCollector``,
``ray``: ``RayCollector``), drawing uniformly random actions for what is left of ``algo.init_random_frames``."""

from __future__ import annotations

import math

import torch
from omegaconf import DictConfig
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import Transform
from torchrl.envs.utils import ExplorationType

from blend_rl.neural.envs import env_factory

__all__ = ["COLLECTOR_BACKENDS", "DISTRIBUTED_LAUNCHERS", "make_collector", "random_frames_left"]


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
