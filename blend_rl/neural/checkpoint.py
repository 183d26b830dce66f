"""Checkpoints, resume, the final ``policy.pt``, and :func:`load_policy` for later runs.

Files (all plain ``torch.save`` dicts of tensors and primitive values, read back with ``weights_only=True``: loading
never unpickles code):

``<run>/checkpoints/ckpt_<frames:012d>.pt``
    format ``blend_rl.neural_checkpoint.v1``: ``frames``, ``updates``, ``signature`` (what must match to resume),
    ``config`` (the resolved run config), ``state`` (:meth:`TrainingState.state_dict`: loss-module weights with the
    target networks and the temperature, optimiser states, counters, evaluation history, RNG states) and
    ``buffer`` (the name of the buffer file, or None).
``<run>/checkpoints/ckpt_<frames:012d>.buffer.pt``
    format ``blend_rl.neural_buffer.v1``, only with ``checkpoint.save_buffer=true``: the stored transitions
    (``data``, a nested dict of tensors), ``length`` and the replay writer's state.
``<run>/policy.pt``
    format ``blend_rl.neural_policy.v1``: what a later run needs to rebuild the trained policy frozen (actor and
    Q-net weights, alpha, gamma, env signature, network sizes); see :func:`load_policy`.

Every file is written to a temporary name in the same folder, fsynced, then ``os.replace``-d into place, so a kill
at any moment leaves either the old set of files or the new one. A checkpoint's buffer file is written before the
checkpoint itself: a checkpoint that exists is complete. Only the newest ``checkpoint.keep`` are kept (by frame
number), and checkpoints past the one just written (left by a session that a resume fell back past) are deleted.
When the newest checkpoint or its buffer file cannot be read (truncated, corrupt), resuming warns and falls back to
the previous one.
"""

from __future__ import annotations

import logging
import os
import random
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from blend_rl.run_folder import DISK_ERRNOS, torch_save

log = logging.getLogger(__name__)

CHECKPOINT_DIR = "checkpoints"
POLICY_FILE = "policy.pt"
BEST_POLICY_FILE = "policy_best.pt"  # drumming runs: the policy of the best validation F1 so far
CHECKPOINT_FORMAT = "blend_rl.neural_checkpoint.v1"
BUFFER_FORMAT = "blend_rl.neural_buffer.v1"
POLICY_FORMAT = "blend_rl.neural_policy.v1"
PRODUCE_HINT = "python train.py experiment=sac_gym"
_NAME = re.compile(r"^ckpt_(\d{12})\.pt$")


class CheckpointError(ValueError):
    """A checkpoint folder is missing, unreadable, or from a run that does not fit this one."""


class PolicyError(ValueError):
    """A policy folder is missing, unreadable, or holds a policy that does not fit the caller."""


# ------------------------------------------------------------------------------------------------------ file I/O


def atomic_save(obj: Any, path: Path) -> Path:
    """``torch.save`` to a temporary file beside ``path``, fsync, then ``os.replace`` (atomic on POSIX)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        torch_save(obj, tmp)  # a full disk raises its OSError (torch.save alone says "unexpected pos")
        os.replace(tmp, path)
    except OSError as exc:
        if exc.errno in DISK_ERRNOS:  # name the file meant, not its temporary
            raise type(exc)(exc.errno, exc.strerror, str(path)) from exc
        raise
    finally:
        if tmp.exists():
            tmp.unlink()
    try:  # make the rename itself durable
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass
    return path


def _load(path: Path) -> Any:
    return torch.load(path, map_location="cpu", weights_only=True)


# ----------------------------------------------------------------------------------------------------------- RNG


def capture_rng() -> dict:
    """torch, numpy and python RNG states as tensors and plain values (``weights_only``-loadable)."""
    _, keys, pos, has_gauss, cached = np.random.get_state()
    version, py_state, gauss_next = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {"keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos), "has_gauss": int(has_gauss),
                  "cached_gaussian": float(cached)},
        "python": {"version": int(version), "state": torch.tensor(py_state, dtype=torch.int64),
                   "gauss_next": gauss_next},
    }


def restore_rng(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["cached_gaussian"]))
    p = state["python"]
    random.setstate((p["version"], tuple(int(x) for x in p["state"].tolist()), p["gauss_next"]))


# -------------------------------------------------------------------------------------------------- checkpoints


def run_signature(cfg: DictConfig, env_sig: dict) -> dict:
    """What a resumed run must share with the run it continues: algorithm, env (config and spaces), networks.

    Budgets (``algo.frames``, evaluation and logging intervals, ``checkpoint.*``, ``collector.*``) may change.
    """
    a = cfg.algo
    return {
        "algo": str(a.name),
        "env": OmegaConf.to_container(cfg.env, resolve=True),
        "env_signature": dict(env_sig),
        "learner": {"alpha": float(a.alpha), "gamma": float(a.gamma), "hidden": [int(h) for h in a.hidden],
                    "activation": str(a.activation), "learn_alpha": bool(a.get("learn_alpha", False)),
                    "num_qvalue_nets": int(a.get("num_qvalue_nets", 1)),
                    # only when set, so that checkpoints written before the key existed still resume
                    **({"critic_layer_norm": True} if a.get("critic_layer_norm", False) else {})},
    }


def _differences(saved: Any, current: Any, prefix: str = "") -> list[str]:
    if isinstance(saved, dict) and isinstance(current, dict):
        out = []
        for key in list(saved) + [k for k in current if k not in saved]:
            out += _differences(saved.get(key), current.get(key), f"{prefix}{key}.")
        return out
    return [] if saved == current else [f"{prefix[:-1]}: {saved!r} there, {current!r} here"]


def _describe(saved: dict, current: dict, diff: list[str], shown: int = 4) -> str:
    """The headline difference (algorithm / env) first, then at most ``shown`` details."""
    who = lambda sig: f"algo={sig['algo']} env={sig['env'].get('name')}"  # noqa: E731
    head = [f"it is {who(saved)}, this run is {who(current)}"] if who(saved) != who(current) else []
    more = f"; and {len(diff) - shown} more" if len(diff) > shown else ""
    return "; ".join(head + diff[:shown]) + more


def checkpoint_dir(run_dir: str | Path) -> Path:
    return Path(run_dir) / CHECKPOINT_DIR


def list_checkpoints(run_dir: str | Path) -> list[Path]:
    """Checkpoint files of a run, oldest first (by frame count in the name)."""
    folder = checkpoint_dir(run_dir)
    if not folder.is_dir():
        return []
    return sorted((p for p in folder.iterdir() if _NAME.match(p.name)), key=checkpoint_frames)


def checkpoint_frames(path: Path) -> int:
    """The frame count in a checkpoint's file name."""
    return int(_NAME.match(Path(path).name)[1])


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

    def __init__(self, run_dir: str | Path, cfg: DictConfig, signature: dict, *, every: int, keep: int,
                 save_buffer: bool):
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
            atomic_save({"format": BUFFER_FORMAT, "frames": state.frames, **state.buffer_state_dict()},
                        self.folder / buffer_name)
        state.last_checkpoint = state.frames
        payload = {"format": CHECKPOINT_FORMAT, "frames": state.frames, "updates": state.updates,
                   "signature": self.signature, "config": self.config, "state": state.state_dict(),
                   "buffer": buffer_name}
        atomic_save(payload, path)
        self.last_path = path
        found = list_checkpoints(self.folder.parent)
        # past this one: a session that a resume fell back past (its newest checkpoint was unreadable)
        stale = [p for p in found if checkpoint_frames(p) > state.frames]
        kept = [p for p in found if checkpoint_frames(p) <= state.frames]
        for old in stale + kept[:-self.keep]:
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
        raise CheckpointError(f"resume={run_dir}: no such run folder. Start a run with `{PRODUCE_HINT}` (its "
                              f"checkpoints go to <run>/{CHECKPOINT_DIR}/) and resume that folder.")
    candidates = list_checkpoints(run_dir)
    if not candidates:
        raise CheckpointError(f"resume={run_dir}: the folder holds no {CHECKPOINT_DIR}/ckpt_*.pt, so it is not a "
                              f"neural run that wrote a checkpoint (runs of `{PRODUCE_HINT}` write one every "
                              f"checkpoint.every frames, on SIGTERM and at the end).")
    problems = []
    for path in reversed(candidates):
        try:
            payload = _load(path)
            if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
                raise CheckpointError(f"not a {CHECKPOINT_FORMAT} file")
            if payload.get("buffer"):
                buffer_path = path.with_name(payload["buffer"])
                if not buffer_path.is_file():
                    raise CheckpointError(f"its replay buffer file {buffer_path.name} is missing")
                payload["buffer_data"] = load_buffer_file(path, payload["buffer"])  # read here: a corrupt one
                # falls back to the previous checkpoint like a corrupt checkpoint does
        except Exception as exc:  # truncated zip, garbage, a pickle with code in it, wrong format
            problems.append(f"{path.name}: {type(exc).__name__}: {exc}")
            warnings.warn(f"cannot read checkpoint {path} ({type(exc).__name__}: {exc}); trying the previous one",
                          stacklevel=2)
            log.warning("cannot read checkpoint %s (%s); trying the previous one", path, exc)
            continue
        if signature is not None:
            diff = _differences(payload["signature"], signature)
            if diff:
                why = _describe(payload["signature"], signature, diff)
                raise CheckpointError(
                    f"resume={run_dir}: that run does not fit this one ({why}). Resume it with its own options: "
                    f"`python train.py {_original_overrides(run_dir)}resume={run_dir}`.")
        return payload, path
    raise CheckpointError(f"resume={run_dir}: no checkpoint there can be read: " + "; ".join(problems))


def _original_overrides(run_dir: Path) -> str:
    """The command-line overrides that started ``run_dir`` (from Hydra's overrides.yaml), ending in a space."""
    path = run_dir / ".hydra" / "overrides.yaml"
    try:
        from blend_rl.config import load_saved_config

        overrides = [o for o in load_saved_config(path) if not str(o).startswith(("resume=", "hydra."))]
    except Exception:
        return "experiment=sac_gym <its env=/algo= options> "
    return "".join(f"{o} " for o in overrides) or "experiment=sac_gym "


def load_buffer_file(checkpoint_path: Path, name: str) -> dict:
    path = checkpoint_path.with_name(name)
    try:
        data = _load(path)
    except Exception as exc:
        raise CheckpointError(f"cannot read replay buffer {path} ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict) or data.get("format") != BUFFER_FORMAT:
        raise CheckpointError(f"{path} is not a {BUFFER_FORMAT} file")
    return data


# ------------------------------------------------------------------------------------------------------- policy


def save_policy(run_dir: str | Path, algo, cfg: DictConfig, env_sig: dict, frames: int,
                filename: str = POLICY_FILE) -> Path:
    """Write ``<run>/policy.pt`` (or ``filename``): the actor and Q-net weights, alpha, and what rebuilds them.

    Draws no random numbers (the run goes on as if nothing had been saved)."""
    a = cfg.algo
    # The fresh modules below only carry the weights out, but building them draws their initial weights from the
    # global generator: without the fork, a mid-run save (policy_best.pt, whenever validation F1 improves) shifted
    # every later random number, and the training depended on when it saved.
    with torch.random.fork_rng(devices=[]):
        actor, q = _policy_weights(algo, a, env_sig)
    payload = {"format": POLICY_FORMAT, "algo": algo.name, "alpha": algo.alpha(), "gamma": float(a.gamma),
               "frames": int(frames), "signature": dict(env_sig),
               "network": {"hidden": [int(h) for h in a.hidden], "activation": str(a.activation),
                           "critic_layer_norm": bool(a.get("critic_layer_norm", False))},
               "env": OmegaConf.to_container(cfg.env, resolve=True), "subreward": cfg.env.get("subreward"),
               "actor": actor, "q": q}
    if algo.q_prior is not None and algo.q_prior.weight:  # shaping=q_init: the critic is a residual over these
        payload["q_prior"] = algo.q_prior.payloads()
        payload["q_prior_coefs"] = [float(c) for c in algo.q_prior.coefs]  # entropy correction: - (n-1) on Q_0
        payload["q_prior_weight"] = float(algo.q_prior.weight)  # < 1 while shaping.prior_fade fades it
    return atomic_save(payload, Path(run_dir) / filename)


def _policy_weights(algo, a: DictConfig, env_sig: dict) -> tuple[dict | None, list[dict]]:
    """The actor's state dict (SAC) and one plain Q-net state dict per critic, unstacked from the loss module."""
    from tensordict import TensorDict

    from blend_rl.neural.networks import make_discrete_q, make_qvalue

    if algo.name == "sac":
        actor = {k: v.detach().cpu().clone() for k, v in algo.policy.state_dict().items()}
        stacked = algo.loss.qvalue_network_params.detach()
        q = []
        for k in range(stacked.shape[0]):
            fresh = make_qvalue(env_sig, a.hidden, a.activation, bool(a.get("critic_layer_norm", False)))
            with torch.no_grad():
                TensorDict.from_module(fresh).update_(stacked[k].cpu())
            q.append({n: t.detach().clone() for n, t in fresh.state_dict().items()})
    else:
        actor = None
        fresh = make_discrete_q(env_sig, a.hidden, a.activation)
        with torch.no_grad():
            TensorDict.from_module(fresh).update_(algo.loss.qvalue_network_params.detach().cpu())
        q = [{n: t.detach().clone() for n, t in fresh.state_dict().items()}]
    return actor, q


@dataclass
class LoadedPolicy:
    """A trained policy rebuilt frozen from a run folder (no gradients, eval mode, on ``device``).

    SAC (``algo == "sac"``): ``q(obs, action)`` is the minimum over the Q-nets (what the critic used);
    ``log_prob`` / ``sample`` come from the TanhNormal actor; ``value(obs, n)`` estimates the soft value
    ``E_a[Q(s, a) - alpha log pi(a|s)]`` from ``n`` actions. Soft-Q (``algo == "soft_q"``): ``q_all(obs)`` is
    ``(..., A)``; the policy is ``softmax(Q / alpha)`` and ``value`` is exact, ``alpha logsumexp(Q / alpha)``.

    A warm-started run (``shaping=q_init``) learned its critic as a residual over its sub-policies' summed
    Q-functions; ``prior`` holds those sub-policies (rebuilt from copies inside ``policy.pt``, so the file stands
    alone), and ``q`` / ``q_all`` include them, scaled by ``prior_weight`` (below 1 where ``shaping.prior_fade``
    was fading it when the file was written; a prior faded to 0 is not in the file). ``source`` is the file's
    payload the policy was rebuilt from.
    """

    algo: str
    alpha: float
    gamma: float
    signature: dict
    env: dict
    subreward: str | None
    frames: int
    path: Path
    device: torch.device
    actor: Any
    q_nets: torch.nn.ModuleList
    prior: tuple = ()
    prior_weight: float = 1.0
    prior_coefs: tuple = ()  # one per prior member (empty: all 1, files from before the entropy correction)
    source: dict | None = None

    @property
    def discrete(self) -> bool:
        return self.algo == "soft_q"

    @torch.no_grad()
    def q_all(self, obs: torch.Tensor) -> torch.Tensor:
        if not self.discrete:
            raise PolicyError(f"q_all needs a discrete-action policy; {self.path} holds a {self.algo} policy "
                              f"(use q(obs, action))")
        obs = obs.to(self.device)
        own = self.q_nets[0](obs)
        return own + self.prior_weight * sum(c * p.q_all(obs) for c, p in self._prior()) if self.prior else own

    def _prior(self):
        return zip(self.prior_coefs or (1.0,) * len(self.prior), self.prior)

    @torch.no_grad()
    def q(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``Q(s, a)`` with shape ``obs.shape[:-1]`` (SAC: min over Q-nets; soft-Q: ``action`` are indices)."""
        obs, action = obs.to(self.device), action.to(self.device)
        if self.discrete:
            return self.q_all(obs).gather(-1, action.long().unsqueeze(-1)).squeeze(-1)
        return self.q_differentiable(obs, action)

    def q_differentiable(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """SAC's ``q`` with gradients to ``obs`` and ``action`` (the weights stay frozen): what a critic that
        builds on this one (``shaping=q_init``) needs for its actor's gradient."""
        obs, action = obs.to(self.device), action.to(self.device)
        obs = obs.expand(*action.shape[:-1], obs.shape[-1])
        own = torch.stack([net(obs, action) for net in self.q_nets]).min(0).values.squeeze(-1)
        if not self.prior:
            return own
        return own + self.prior_weight * sum(c * p.q_differentiable(obs, action) for c, p in self._prior())

    def _dist(self, obs: torch.Tensor):
        from tensordict import TensorDict

        td = TensorDict({self.signature["observation_key"]: obs.to(self.device)}, obs.shape[:-1])
        return self.actor.get_dist(td)

    @torch.no_grad()
    def log_prob(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``log pi(a|s)`` with shape ``obs.shape[:-1]`` (broadcast over leading sample dimensions of ``action``)."""
        if self.discrete:
            logp = torch.log_softmax(self.q_all(obs) / self.alpha, dim=-1)
            return logp.gather(-1, action.to(self.device).long().unsqueeze(-1)).squeeze(-1)
        low = torch.tensor(self.signature["action_low"], device=self.device)
        high = torch.tensor(self.signature["action_high"], device=self.device)
        eps = 1e-6 * (high - low)
        action = torch.minimum(torch.maximum(action.to(self.device), low + eps), high - eps)  # tanh is open
        return self._dist(obs).log_prob(action)

    @torch.no_grad()
    def sample(self, obs: torch.Tensor, n: int = 1) -> torch.Tensor:
        """``n`` actions per observation: ``(n, *batch, action_dim)`` (SAC) or ``(n, *batch)`` indices (soft-Q)."""
        if self.discrete:
            probs = torch.softmax(self.q_all(obs) / self.alpha, dim=-1)
            flat = torch.multinomial(probs.reshape(-1, probs.shape[-1]), n, replacement=True)
            return flat.T.reshape(n, *probs.shape[:-1])
        return self._dist(obs).sample((n,))

    @torch.no_grad()
    def value(self, obs: torch.Tensor, n: int = 32) -> torch.Tensor:
        """Soft state value ``V(s)`` with shape ``obs.shape[:-1]`` (exact for soft-Q, ``n``-sample mean for SAC)."""
        if self.discrete:
            return self.alpha * torch.logsumexp(self.q_all(obs) / self.alpha, dim=-1)
        actions = self.sample(obs, n)
        return (self.q(obs.to(self.device), actions) - self.alpha * self.log_prob(obs, actions)).mean(0)


def load_policy(run_dir: str | Path, device: str | torch.device = "cpu", *, algo: str | None = None,
                signature: dict | None = None, alpha: float | None = None, gamma: float | None = None,
                filename: str = POLICY_FILE) -> LoadedPolicy:
    """Rebuild the trained policy of a neural run folder, frozen, for a later run (e.g. value shaping).

    The optional arguments are checked against what the folder holds (the algorithm, the env signature of
    :func:`blend_rl.neural.envs.env_signature`, the temperature and the discount); a mismatch is refused.
    Draws no random numbers (a run that loads sub-policies goes on as the same seed's run without them).

    Raises:
        PolicyError: naming the folder and the command that produces a compatible one.
    """
    run_dir = Path(run_dir)
    hint = (f"Produce one with `{PRODUCE_HINT} env=<env> [algo=soft_q] [env.subreward=<name>]` (its run folder "
            f"holds {POLICY_FILE} once the run has finished).")
    if not run_dir.is_dir():
        raise PolicyError(f"policy folder {run_dir} does not exist. {hint}")
    path = run_dir / filename
    if filename != POLICY_FILE and not path.is_file():
        raise PolicyError(f"{run_dir} holds no {filename} (only runs with validation figures, e.g. "
                          f"experiment=drum_sac, "
                          f"write one); use its final {POLICY_FILE} instead")
    if not path.is_file():
        if list_checkpoints(run_dir):
            raise PolicyError(f"{run_dir} holds checkpoints but no {POLICY_FILE}: the run did not finish. Finish it "
                              f"with `python train.py {_original_overrides(run_dir)}resume={run_dir}`.")
        raise PolicyError(f"{run_dir} holds no {POLICY_FILE}, so it is not a finished neural run. {hint}")
    try:
        data = _load(path)
    except Exception as exc:
        raise PolicyError(f"cannot read {path} ({type(exc).__name__}: {exc}). {hint}") from exc
    if not isinstance(data, dict) or data.get("format") != POLICY_FORMAT:
        raise PolicyError(f"{path} is not a {POLICY_FORMAT} file. {hint}")
    problems = []
    if algo is not None and data["algo"] != algo:
        problems.append(f"it is a {data['algo']} policy, {algo} is needed")
    if signature is not None:
        problems += _differences(data["signature"], dict(signature))
    if alpha is not None and abs(data["alpha"] - alpha) > 1e-6 * max(1.0, abs(alpha)):
        problems.append(f"it was trained at alpha={data['alpha']:g}, this run uses alpha={alpha:g} (soft values and "
                        f"log-policies depend on it)")
    if gamma is not None and abs(data["gamma"] - gamma) > 1e-12:
        problems.append(f"it was trained with gamma={data['gamma']:g}, this run uses gamma={gamma:g}")
    if problems:
        raise PolicyError(f"the policy in {run_dir} does not fit: " + "; ".join(problems) + f". {hint}")
    from blend_rl.device import resolve_device

    return _rebuild(data, run_dir, resolve_device(device))  # device=auto: cuda when present


def _rebuild(data: dict, run_dir: Path, device: torch.device) -> LoadedPolicy:
    """The frozen modules of a checked ``policy.pt`` payload, with its warm-start prior (``q_prior``), if any."""
    from blend_rl.neural.networks import StateActionMLP, make_actor, make_discrete_q

    sig, net = data["signature"], data["network"]
    actor = None
    # The modules are built on the CPU, whose initial weights (overwritten next) draw from the global generator:
    # without the fork, a shaped learner (which loads its sub-policies) drew other replay batches and exploration
    # noise than the unshaped learner of the same seed, so a paired comparison of the modes compared two draws.
    with torch.random.fork_rng(devices=[]):
        if data["algo"] == "sac":
            actor = make_actor(sig, net["hidden"], net["activation"])
            actor.load_state_dict(data["actor"])
            q_nets = []
            for state in data["q"]:
                q = StateActionMLP(sig["observation_dim"], sig["action_dim"], net["hidden"], net["activation"],
                                   bool(net.get("critic_layer_norm", False)))  # absent in files older than the key
                q.load_state_dict({k.removeprefix("module."): v for k, v in state.items()})
                q_nets.append(q)
        else:
            module = make_discrete_q(sig, net["hidden"], net["activation"])
            module.load_state_dict(data["q"][0])
            q_nets = [module.module]
    q_nets = torch.nn.ModuleList(q_nets).to(device).eval().requires_grad_(False)
    if actor is not None:
        actor = actor.to(device).eval().requires_grad_(False)
    prior = tuple(_rebuild(d, run_dir, device) for d in data.get("q_prior", ()))  # absent: no warm start
    return LoadedPolicy(algo=data["algo"], alpha=float(data["alpha"]), gamma=float(data["gamma"]), signature=sig,
                        env=data["env"], subreward=data["subreward"], frames=int(data["frames"]), path=run_dir,
                        device=device, actor=actor, q_nets=q_nets, prior=prior,
                        prior_weight=float(data.get("q_prior_weight", 1.0)),
                        prior_coefs=tuple(float(c) for c in data.get("q_prior_coefs", ())), source=data)
