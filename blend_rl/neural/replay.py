"""The loop's replay buffer: :func:`make_replay_buffer` (uniform replay on ``LazyTensorStorage``) and
:class:`LeanSampler`, the per-update sample of the loss keys into preallocated tensors for a plain buffer."""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, RandomSampler, TensorDictReplayBuffer
from torchrl.envs import Transform

from blend_rl.neural.demo_replay import LOSS_KEYS, online_batch_size, shaping_keys
from blend_rl.shaping.transform import FadeOnSample

__all__ = ["LeanSampler", "make_replay_buffer"]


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

    The same indices as ``rb.sample()`` (``storage._rand_given_ndim``'s ``torch.randint`` on the storage's generator
    and device, called directly: the method sits behind two ``torch.compile``-disable wrappers), gathered by one
    ``index_select(out=...)`` per key (the loss keys, and the raw reward of env-side shaping when the storage holds
    it, with a fade its terms and their scales) into a batch tensordict built once; no tensordict indexing of every
    stored key, no sampler / transform machinery per update. Only for a uniform buffer without a transform or with
    :class:`FadeOnSample` alone (applied to the batch here): shaping on replay (``shaping.where=replay``) or
    demonstrations take ``rb.sample()``. The batch is overwritten by the next call
    (the loop is done with it by then: its update has run backward).
    """

    def __init__(self, rb: TensorDictReplayBuffer):
        self.rb, self.n = rb, int(rb._batch_size)
        self._storage = None  # the storage's tensordict the gathers read from (a restored buffer may replace it)
        self._rescale = None  # the buffer's FadeOnSample, set with the gathers

    @staticmethod
    def applies(rb: TensorDictReplayBuffer) -> bool:
        return (
            isinstance(rb.storage, LazyTensorStorage)
            and isinstance(rb.sampler, RandomSampler)
            and (len(rb._transform) == 0 or LeanSampler._fade(rb) is not None)
            and rb._batch_size is not None
        )

    @staticmethod
    def _fade(rb: TensorDictReplayBuffer) -> FadeOnSample | None:
        """The buffer's only transform if it is a :class:`FadeOnSample` (an env-side faded potential), else None."""
        ts = list(rb._transform)
        return ts[0] if len(ts) == 1 and isinstance(ts[0], FadeOnSample) else None

    def _build(self, stored: TensorDictBase) -> None:
        self._rescale = LeanSampler._fade(self.rb)  # applied to each gathered batch, as rb.sample() would
        keys = list(LOSS_KEYS) + shaping_keys(stored.get("next"))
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
        if storage.ndim == 1:  # Storage._rand_given_ndim's draw, without its two torch.compile-disable wrappers
            idx = torch.randint(0, len(storage), (self.n,), generator=storage._rng, device=storage.device)
        else:
            idx = storage._rand_given_ndim(self.n)
        for src, dst in self._pairs:
            torch.index_select(src, 0, idx, out=dst)
        return self.batch if self._rescale is None else self._rescale(self.batch)
