"""One gradient update of the loop: :func:`update` (the sum of the ``loss_*`` terms, the optimisers, the
target-network update, refused before any weight changes when the loss is not finite), :func:`graph_update` (the
same with no host synchronisation, for ``algo.cudagraphs``), :func:`check_finite`, and :class:`LossStats` (the
interval means of the loss outputs). :func:`blend_rl.neural.loop.make_update_step` picks between them."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDictBase

from blend_rl.neural.losses import Algorithm

__all__ = ["LossStats", "NonFiniteLossError", "check_finite", "graph_update", "update"]


class NonFiniteLossError(ValueError):
    """A loss term became NaN or infinite; the run stops before applying that update."""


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
    total = _total(out, terms)
    if not bool(torch.isfinite(total)):
        bad = [f"{k}={out.get(k).item():g}" for k in terms if not bool(torch.isfinite(out.get(k)))]
        raise NonFiniteLossError(
            f"non-finite loss at frame {frames}: {', '.join(bad) or f'sum={total.item():g}'}. The run stopped before "
            f"applying this update; the last good checkpoint in <run>/checkpoints/ is kept. Lower the learning "
            f"rates, set algo.grad_clip, or check the env's rewards."
        )
    _step(algo, total, grad_clip)
    return out.detach()


def _total(out: TensorDictBase, terms: list[str]):
    """The sum of the ``terms`` of ``out`` (not ``sum()``: its ``0 +`` is one more op per update)."""
    total = out.get(terms[0])
    for k in terms[1:]:
        total = total + out.get(k)
    return total


def _step(algo: Algorithm, total, grad_clip: float | None) -> None:
    """One backward of ``total``, every optimiser (gradients clipped if asked), then the target update."""
    for opt in algo.optimizers.values():
        opt.zero_grad(set_to_none=True)
    total.backward()
    for opt in algo.optimizers.values():
        if grad_clip is not None:
            torch.nn.utils.clip_grad_norm_([p for g in opt.param_groups for p in g["params"]], float(grad_clip))
        opt.step()
    algo.target_updater.step()


def graph_update(algo: Algorithm, *, grad_clip: float | None, loss=None) -> Callable[[TensorDictBase], TensorDictBase]:
    """The update :func:`update` does (sum of the ``loss_*`` terms, one backward, every optimiser, the target
    update) as one function of the batch with no host synchronisation inside, which ``algo.cudagraphs`` captures;
    the finite-loss check is the caller's, on its output."""

    def step(batch: TensorDictBase) -> TensorDictBase:
        out = (algo.loss if loss is None else loss)(batch)
        _step(algo, _total(out, [k for k in out.keys() if k.startswith("loss_")]), grad_clip)
        return out.detach()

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


class LossStats:
    """Means of the loss module's scalar outputs over a logging interval, summed on the outputs' device as they come.

    :meth:`add` adds the scalar (one-element) tensors of an output into running sums, one ``torch._foreach_add_``
    per update, and reads nothing back to the host (no ``.item()``, no device sync); :meth:`pop` reads the means at
    log time. Keeping every update's outputs until then instead (tens of thousands of small tensors between two
    logs) interleaves long-lived small allocations with the update's large short-lived ones: the CPU heap fragments
    and grows, tens of fresh pages are faulted in per update (measured: ~40-70 minor page faults per update, ~0.3-0.6
    CPU-ms of system time, against 0 for the same update without them). The sums are float64; each key's mean is
    over the outputs that carried it.
    """

    def __init__(self):
        # per key layout of an output (its top-level keys in order): (scalar keys, their running sums, count)
        self._layouts: dict[tuple, list] = {}

    def add(self, out: TensorDictBase) -> None:
        layout = tuple(out.keys())
        entry = self._layouts.get(layout)
        if entry is None:
            keys = [k for k in layout if isinstance(v := out.get(k), torch.Tensor) and v.numel() == 1]
            sums = [torch.zeros(out.get(k).shape, dtype=torch.float64, device=out.get(k).device) for k in keys]
            entry = self._layouts[layout] = [keys, sums, 0]
        if entry[0]:
            with torch.no_grad():  # a sum that records no graph, whatever the outputs carry
                torch._foreach_add_(entry[1], [out.get(k) for k in entry[0]])
        entry[2] += 1

    def pop(self) -> dict[str, float]:
        totals: dict[str, list] = {}
        for keys, sums, count in self._layouts.values():
            if count:
                for k, v in zip(keys, sums, strict=True):
                    t = totals.setdefault(k, [0.0, 0])
                    t[0], t[1] = t[0] + float(v.sum()), t[1] + count
        self._layouts = {}
        return {k: total / count for k, (total, count) in totals.items()}
