"""Training checkpoints: write, list, load and prune them (the :class:`~blend_rl.neural.loop.TrainingState`
payloads), resume, RNG state.

The saved-policy artefact (``policy.pt``, :func:`load_policy`, :class:`LoadedPolicy`) lives in
:mod:`blend_rl.neural.saved_policy`; its names are re-exported here so that older imports keep working.

Files (all plain ``torch.save`` dicts of tensors and primitive values with a ``format`` / ``version`` header,
written and read by :class:`blend_rl.versioned.FileFormat` with ``weights_only=True``: loading never unpickles code):

``<run>/checkpoints/ckpt_<frames:012d>.pt``
    format ``blend_rl.neural_checkpoint`` version 1: ``frames``, ``updates``, ``signature`` (what must match to resume),
    ``config`` (the resolved run config), ``state`` (:meth:`TrainingState.state_dict`: loss-module weights with the
    target networks and the temperature, optimiser states, counters, evaluation history, RNG states) and
    ``buffer`` (the name of the buffer file, or None).
``<run>/checkpoints/ckpt_<frames:012d>.buffer.pt``
    format ``blend_rl.neural_buffer`` version 1, only with ``checkpoint.save_buffer=true``: the stored transitions
    (``data``, a nested dict of tensors), ``length`` and the replay writer's state.
``<run>/policy.pt``
    format ``blend_rl.neural_policy`` version 2 (version 1 still read): see :mod:`blend_rl.neural.saved_policy`.

Every file is written to a temporary name in the same folder, fsynced, then ``os.replace``-d into place, so a kill
at any moment leaves either the old set of files or the new one. A checkpoint's buffer file is written before the
checkpoint itself: a checkpoint that exists is complete. Only the newest ``checkpoint.keep`` are kept (by frame
number), and checkpoints past the one just written (left by a session that a resume fell back past) are deleted.
When the newest checkpoint or its buffer file cannot be read (truncated, corrupt), resuming warns and falls back to
the previous one.
"""

from __future__ import annotations

import logging
import random
import warnings
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from blend_rl.neural.files import (  # noqa: F401  (re-exported: the checkpoint folder's names and helpers)
    _NAME,
    CHECKPOINT_DIR,
    PRODUCE_HINT,
    atomic_save,
    checkpoint_dir,
    checkpoint_frames,
    differences,
    list_checkpoints,
    load_file,
    original_overrides,
)
from blend_rl.neural.saved_policy import (  # noqa: F401  (re-exported: the saved policy's home is saved_policy)
    BEST_POLICY_FILE,
    POLICY_FILE,
    POLICY_FORMAT,
    LoadedPolicy,
    PolicyError,
    load_policy,
    save_policy,
)
from blend_rl.versioned import FileFormat

log = logging.getLogger(__name__)

_original_overrides = original_overrides  # the old private name (run.py, tests)


class CheckpointError(ValueError):
    """A checkpoint folder is missing, unreadable, or from a run that does not fit this one."""


CHECKPOINT_FORMAT = FileFormat(
    "blend_rl.neural_checkpoint",
    1,
    what="training checkpoint",
    fix="start the run afresh (a checkpoint of another code version cannot be resumed)",
    error=CheckpointError,
)
BUFFER_FORMAT = FileFormat(
    "blend_rl.neural_buffer",
    1,
    what="replay buffer",
    fix="resume from the previous checkpoint or start afresh",
    error=CheckpointError,
)


# ---------------------------------------------------------------------------------------------------------------- RNG


def capture_rng() -> dict:
    """torch, numpy and python RNG states as tensors and plain values (``weights_only``-loadable)."""
    _, keys, pos, has_gauss, cached = np.random.get_state()
    version, py_state, gauss_next = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached),
        },
        "python": {
            "version": int(version),
            "state": torch.tensor(py_state, dtype=torch.int64),
            "gauss_next": gauss_next,
        },
    }


def restore_rng(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(
        ("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached_gaussian"])
    )
    p = state["python"]
    random.setstate((p["version"], tuple(int(x) for x in p["state"].tolist()), p["gauss_next"]))


# -------------------------------------------------------------------------------------------------------- checkpoints


def run_signature(cfg: DictConfig, env_sig: dict) -> dict:
    """What a resumed run must share with the run it continues: algorithm, env (config and spaces), networks.

    Budgets (``algo.frames``, evaluation and logging intervals, ``checkpoint.*``, ``collector.*``) may change.
    """
    a = cfg.algo
    return {
        "algo": str(a.name),
        "env": OmegaConf.to_container(cfg.env, resolve=True),
        "env_signature": dict(env_sig),
        "learner": {
            "alpha": float(a.alpha),
            "gamma": float(a.gamma),
            "hidden": [int(h) for h in a.hidden],
            "activation": str(a.activation),
            "learn_alpha": bool(a.get("learn_alpha", False)),
            "num_qvalue_nets": int(a.get("num_qvalue_nets", 1)),
            # only when set, so that checkpoints written before the key existed still resume
            **({"critic_layer_norm": True} if a.get("critic_layer_norm", False) else {}),
        },
    }


def _describe(saved: dict, current: dict, diff: list[str], shown: int = 4) -> str:
    """The headline difference (algorithm / env) first, then at most ``shown`` details."""
    who = lambda sig: f"algo={sig['algo']} env={sig['env'].get('name')}"  # noqa: E731
    head = [f"it is {who(saved)}, this run is {who(current)}"] if who(saved) != who(current) else []
    more = f"; and {len(diff) - shown} more" if len(diff) > shown else ""
    return "; ".join(head + diff[:shown]) + more


class Checkpointer:
    """Writes checkpoints of a :class:`~blend_rl.neural.loop.TrainingState` into ``<run>/checkpoints/``.

    Args:
        run_dir: the run folder.
        cfg: the run config (stored resolved in every checkpoint).
        signature: :func:`run_signature` of this run.
        every: frames between periodic checkpoints (0 = none; the loop still writes one at the end and on SIGTERM).
        keep: newest checkpoints kept.
        save_buffer: also write the replay buffer.
    """

    def __init__(
        self, run_dir: str | Path, cfg: DictConfig, signature: dict, *, every: int, keep: int, save_buffer: bool
    ):
        if keep < 1:
            raise ValueError(f"checkpoint.keep must be >= 1 (got {keep})")
        if every < 0:
            raise ValueError(f"checkpoint.every must be >= 0 (got {every})")
        self.folder = checkpoint_dir(run_dir)
        self.config = OmegaConf.to_container(cfg, resolve=True)
        self.signature = signature
        self.every, self.keep, self.save_buffer = int(every), int(keep), bool(save_buffer)
        self.last_path: Path | None = None

    def due(self, frames: int, last: int) -> bool:
        return self.every > 0 and frames - last >= self.every

    def save(self, state) -> Path:
        """Write one checkpoint of ``state`` (and its buffer), then delete all but the newest ``keep``."""
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"ckpt_{state.frames:012d}.pt"
        buffer_name = None
        if self.save_buffer:
            buffer_name = path.name.replace(".pt", ".buffer.pt")
            BUFFER_FORMAT.save({"frames": state.frames, **state.buffer_state_dict()}, self.folder / buffer_name)
        state.last_checkpoint = state.frames
        payload = {
            "frames": state.frames,
            "updates": state.updates,
            "signature": self.signature,
            "config": self.config,
            "state": state.state_dict(),
            "buffer": buffer_name,
        }
        CHECKPOINT_FORMAT.save(payload, path)
        self.last_path = path
        found = list_checkpoints(self.folder.parent)
        # past this one: a session that a resume fell back past (its newest checkpoint was unreadable)
        stale = [p for p in found if checkpoint_frames(p) > state.frames]
        kept = [p for p in found if checkpoint_frames(p) <= state.frames]
        for old in stale + kept[: -self.keep]:
            old.unlink(missing_ok=True)
            old.with_name(old.name.replace(".pt", ".buffer.pt")).unlink(missing_ok=True)
        return path


def make_checkpointer(cfg: DictConfig, run_dir: str | Path, signature: dict) -> Checkpointer:
    """The :class:`Checkpointer` of ``cfg.checkpoint`` for ``run_dir``."""
    c = cfg.checkpoint
    return Checkpointer(run_dir, cfg, signature, every=int(c.every), keep=int(c.keep), save_buffer=bool(c.save_buffer))


def load_latest_checkpoint(run_dir: str | Path, signature: dict | None = None) -> tuple[dict, Path]:
    """The newest readable checkpoint of ``run_dir`` (falling back, with a warning, past unreadable ones).

    Args:
        signature: when given, the checkpoint's :func:`run_signature` must equal it.

    Raises:
        CheckpointError: naming the folder and what to do, when there is no folder, no checkpoint, no readable
            checkpoint, or the run does not fit.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise CheckpointError(
            f"resume={run_dir}: no such run folder. Start a run with `{PRODUCE_HINT}` (its "
            f"checkpoints go to <run>/{CHECKPOINT_DIR}/) and resume that folder."
        )
    candidates = list_checkpoints(run_dir)
    if not candidates:
        raise CheckpointError(
            f"resume={run_dir}: the folder holds no {CHECKPOINT_DIR}/ckpt_*.pt, so it is not a "
            f"neural run that wrote a checkpoint (runs of `{PRODUCE_HINT}` write one every "
            f"checkpoint.every frames, on SIGTERM and at the end)."
        )
    problems = []
    for path in reversed(candidates):
        try:
            payload = CHECKPOINT_FORMAT.load(path)
            if payload.get("buffer"):
                buffer_path = path.with_name(payload["buffer"])
                if not buffer_path.is_file():
                    raise CheckpointError(f"its replay buffer file {buffer_path.name} is missing")
                payload["buffer_data"] = load_buffer_file(path, payload["buffer"])  # read here: a corrupt one
                # falls back to the previous checkpoint like a corrupt checkpoint does
        except Exception as exc:  # truncated zip, garbage, a pickle with code in it, wrong format
            problems.append(f"{path.name}: {type(exc).__name__}: {exc}")
            warnings.warn(
                f"cannot read checkpoint {path} ({type(exc).__name__}: {exc}); trying the previous one", stacklevel=2
            )
            log.warning("cannot read checkpoint %s (%s); trying the previous one", path, exc)
            continue
        if signature is not None:
            diff = differences(payload["signature"], signature)
            if diff:
                why = _describe(payload["signature"], signature, diff)
                raise CheckpointError(
                    f"resume={run_dir}: that run does not fit this one ({why}). Resume it with its own options: "
                    f"`python train.py {original_overrides(run_dir)}resume={run_dir}`."
                )
        return payload, path
    raise CheckpointError(f"resume={run_dir}: no checkpoint there can be read: " + "; ".join(problems))


def load_buffer_file(checkpoint_path: Path, name: str) -> dict:
    path = checkpoint_path.with_name(name)
    return BUFFER_FORMAT.load(path)
