"""The saved policy: ``policy.pt``, its format, and :func:`load_policy`, which rebuilds it frozen as a
:class:`LoadedPolicy` for later runs (value shaping, the warm start, evaluation, the shipped drum policy).

``<run>/policy.pt`` (and ``policy_best.pt`` of runs with validation figures), format ``blend_rl.neural_policy``
version 2 (:data:`POLICY_FORMAT`; version 1 files, which cannot carry a ``gpi_init`` prior, still load): a plain
``torch.save`` dict of tensors and primitive values, written and read back by :class:`blend_rl.versioned.FileFormat`
(atomic; ``weights_only=True``): what a later run needs to rebuild the trained policy frozen (actor and Q-net
weights, alpha, gamma, env signature, network sizes, the env config and sub-reward, and a warm start's prior:
``q_prior`` for ``q_init``, ``gpi_prior`` for ``gpi_init``). Version 2 is version 1 plus the optional ``gpi_prior``
(one :meth:`~blend_rl.neural.networks.SuccessorCritics.payload` per sub-policy).

:meth:`LoadedPolicy.soft_value` is a policy's soft value as a :class:`~blend_rl.shaping.transform.SoftValue` (what
:class:`~blend_rl.shaping.transform.ValueShaping` takes); :attr:`LoadedPolicy.actor_parts` the actor's MLP, parameter
extractor and ``TanhNormal`` bounds (:func:`blend_rl.neural.networks.actor_parts`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from blend_rl.neural.files import PRODUCE_HINT, differences, list_checkpoints, original_overrides
from blend_rl.neural.networks import (
    ActorParts,
    StateActionMLP,
    SuccessorCritics,
    actor_parts,
    make_actor,
    make_discrete_q,
    make_qvalue,
)
from blend_rl.shaping.transform import DiscreteSoftQValue, SACSoftValue, SoftValue
from blend_rl.shaping.values import log_policy, soft_value
from blend_rl.shaping.values import policy as boltzmann
from blend_rl.versioned import FileFormat

POLICY_FILE = "policy.pt"
BEST_POLICY_FILE = "policy_best.pt"  # drumming runs: the policy of the best validation F1 so far


class PolicyError(ValueError):
    """A policy folder is missing, unreadable, or holds a policy that does not fit the caller."""


POLICY_FORMAT = FileFormat(
    "blend_rl.neural_policy",
    2,  # 2: the optional gpi_prior (shaping=gpi_init); 1: files from before it, read as they are
    reads=(1, 2),
    what="saved neural policy",
    fix=f"train it again with `{PRODUCE_HINT}` (its run folder holds {POLICY_FILE})",
    error=PolicyError,
)


def save_policy(
    run_dir: str | Path, algo, cfg: DictConfig, env_sig: dict, frames: int, filename: str = POLICY_FILE
) -> Path:
    """Write ``<run>/policy.pt`` (or ``filename``): the actor and Q-net weights, alpha, and what rebuilds them.

    Draws no random numbers (the run goes on as if nothing had been saved)."""
    a = cfg.algo
    # The fresh modules below only carry the weights out, but building them draws their initial weights from the
    # global generator: without the fork, a mid-run save (policy_best.pt, whenever validation F1 improves) shifted
    # every later random number, and the training depended on when it saved.
    with torch.random.fork_rng(devices=[]):
        actor, q = _policy_weights(algo, a, env_sig)
    payload = {
        "algo": algo.name,
        "alpha": algo.alpha(),
        "gamma": float(a.gamma),
        "frames": int(frames),
        "signature": dict(env_sig),
        "network": {
            "hidden": [int(h) for h in a.hidden],
            "activation": str(a.activation),
            "critic_layer_norm": bool(a.get("critic_layer_norm", False)),
        },
        "env": OmegaConf.to_container(cfg.env, resolve=True),
        "subreward": cfg.env.get("subreward"),
        "actor": actor,
        "q": q,
    }
    if algo.q_prior is not None and algo.q_prior.weight:  # q_init / gpi_init: the critic is a residual over these
        payload.update(algo.q_prior.saved_entries())  # q_prior (+ coefs) or gpi_prior, and q_prior_weight
    return POLICY_FORMAT.save(payload, Path(run_dir) / filename)


def _policy_weights(algo, a: DictConfig, env_sig: dict) -> tuple[dict | None, list[dict]]:
    """The actor's state dict (SAC) and one plain Q-net state dict per critic, unstacked from the loss module."""
    from tensordict import TensorDict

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
    was fading it when the file was written; a prior faded to 0 is not in the file). A ``shaping=gpi_init`` run's
    prior is ``max_i Q^{pi_i}_r`` instead: ``gpi_prior`` holds the sub-policies' successor critics
    (:class:`~blend_rl.neural.networks.SuccessorCritics`), scaled by ``prior_weight`` likewise. ``source`` is the
    file's payload the policy was rebuilt from.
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
    gpi_prior: tuple = ()  # gpi_init: one SuccessorCritics per sub-policy; the prior is max_i of their task values

    @property
    def has_prior(self) -> bool:
        """Whether ``q`` / ``q_all`` include a warm start's prior (``q_init`` or ``gpi_init``)."""
        return bool(self.prior or self.gpi_prior)

    @property
    def discrete(self) -> bool:
        return self.algo == "soft_q"

    @property
    def actor_parts(self) -> ActorParts:
        """The SAC actor's MLP, parameter extractor and ``TanhNormal`` bounds
        (:func:`~blend_rl.neural.networks.actor_parts`)."""
        if self.discrete:
            raise PolicyError(f"actor_parts needs a SAC policy; {self.path} holds a {self.algo} policy (no actor)")
        return actor_parts(self.actor)

    def soft_value(self, n_samples: int = 4) -> SoftValue:
        """This policy's soft value ``V(s)`` as a :class:`~blend_rl.shaping.transform.SoftValue` (what
        :class:`~blend_rl.shaping.transform.ValueShaping` takes): exact ``alpha logsumexp(Q / alpha)`` for soft-Q;
        for SAC the mean of ``Q - alpha log pi`` over ``n_samples`` actions from fixed noise
        (:func:`~blend_rl.shaping.transform.fixed_noise`), with this policy's own (clamped) ``log_prob``."""
        if self.discrete:
            return DiscreteSoftQValue(self.q_all, self.alpha)
        return _SACValue(self, int(n_samples))

    @torch.no_grad()
    def q_all(self, obs: torch.Tensor) -> torch.Tensor:
        if not self.discrete:
            raise PolicyError(
                f"q_all needs a discrete-action policy; {self.path} holds a {self.algo} policy (use q(obs, action))"
            )
        obs = obs.to(self.device)
        own = self.q_nets[0](obs)
        return own + self.prior_weight * self._prior_q(obs) if self.has_prior else own

    def _prior(self):
        return zip(self.prior_coefs or (1.0,) * len(self.prior), self.prior)

    def _prior_q(self, obs: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        """The unweighted prior: ``sum_i c_i Q_i`` (q_init) and / or ``max_i Q^{pi_i}_r`` (gpi_init); discrete
        ``(..., A)`` (``action=None``), continuous ``(...)`` at ``action`` (differentiable in it)."""
        total = 0.0
        if self.prior:
            total = sum(
                c * (p.q_all(obs) if action is None else p.q_differentiable(obs, action)) for c, p in self._prior()
            )
        if self.gpi_prior:
            total = total + torch.stack([c.task_q(obs, action) for c in self.gpi_prior]).max(0).values
        return total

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
        if not self.has_prior:
            return own
        return own + self.prior_weight * self._prior_q(obs, action)

    def _dist(self, obs: torch.Tensor):
        from tensordict import TensorDict

        td = TensorDict({self.signature["observation_key"]: obs.to(self.device)}, obs.shape[:-1])
        return self.actor.get_dist(td)

    @torch.no_grad()
    def log_prob(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``log pi(a|s)`` with shape ``obs.shape[:-1]`` (broadcast over leading sample dimensions of ``action``)."""
        if self.discrete:
            logp = log_policy(self.q_all(obs), self.alpha)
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
            probs = boltzmann(self.q_all(obs), self.alpha)
            flat = torch.multinomial(probs.reshape(-1, probs.shape[-1]), n, replacement=True)
            return flat.T.reshape(n, *probs.shape[:-1])
        return self._dist(obs).sample((n,))

    @torch.no_grad()
    def value(self, obs: torch.Tensor, n: int = 32) -> torch.Tensor:
        """Soft state value ``V(s)`` with shape ``obs.shape[:-1]`` (exact for soft-Q, ``n``-sample mean for SAC)."""
        if self.discrete:
            return soft_value(self.q_all(obs), self.alpha)
        actions = self.sample(obs, n)
        return (self.q(obs.to(self.device), actions) - self.alpha * self.log_prob(obs, actions)).mean(0)


class _SACValue(SACSoftValue):
    """A SAC :class:`LoadedPolicy`'s soft value, with the policy's own (clamped, bounded) log-probability."""

    def __init__(self, policy: LoadedPolicy, n_samples: int):
        super().__init__(policy._dist, policy.q, policy.alpha, n_samples, policy.signature["action_dim"])
        self._policy = policy

    def log_prob(self, obs, action):
        return self._policy.log_prob(obs, action)


def load_policy(
    run_dir: str | Path,
    device: str | torch.device = "cpu",
    *,
    algo: str | None = None,
    signature: dict | None = None,
    alpha: float | None = None,
    gamma: float | None = None,
    filename: str = POLICY_FILE,
) -> LoadedPolicy:
    """Rebuild the trained policy of a neural run folder, frozen, for a later run (e.g. value shaping).

    The optional arguments are checked against what the folder holds (the algorithm, the env signature of
    :func:`blend_rl.neural.envs.env_signature`, the temperature and the discount); a mismatch is refused.
    Draws no random numbers (a run that loads sub-policies goes on as the same seed's run without them).

    Raises:
        PolicyError: naming the folder and the command that produces a compatible one.
    """
    run_dir = Path(run_dir)
    hint = (
        f"Produce one with `{PRODUCE_HINT} env=<env> [algo=soft_q] [env.subreward=<name>]` (its run folder "
        f"holds {POLICY_FILE} once the run has finished)."
    )
    if not run_dir.is_dir():
        raise PolicyError(f"policy folder {run_dir} does not exist. {hint}")
    path = run_dir / filename
    if filename != POLICY_FILE and not path.is_file():
        raise PolicyError(
            f"{run_dir} holds no {filename} (only runs with validation figures, e.g. "
            f"experiment=drum_sac, "
            f"write one); use its final {POLICY_FILE} instead"
        )
    if not path.is_file():
        if list_checkpoints(run_dir):
            raise PolicyError(
                f"{run_dir} holds checkpoints but no {POLICY_FILE}: the run did not finish. Finish it "
                f"with `python train.py {original_overrides(run_dir)}resume={run_dir}`."
            )
        raise PolicyError(f"{run_dir} holds no {POLICY_FILE}, so it is not a finished neural run. {hint}")
    data = POLICY_FORMAT.load(path, fix=hint)  # unreadable, another format or version: one PolicyError line
    problems = []
    if algo is not None and data["algo"] != algo:
        problems.append(f"it is a {data['algo']} policy, {algo} is needed")
    if signature is not None:
        problems += differences(data["signature"], dict(signature))
    if alpha is not None and abs(data["alpha"] - alpha) > 1e-6 * max(1.0, abs(alpha)):
        problems.append(
            f"it was trained at alpha={data['alpha']:g}, this run uses alpha={alpha:g} (soft values and "
            f"log-policies depend on it)"
        )
    if gamma is not None and abs(data["gamma"] - gamma) > 1e-12:
        problems.append(f"it was trained with gamma={data['gamma']:g}, this run uses gamma={gamma:g}")
    if problems:
        raise PolicyError(f"the policy in {run_dir} does not fit: " + "; ".join(problems) + f". {hint}")
    from blend_rl.device import resolve_device

    return _rebuild(data, run_dir, resolve_device(device))  # device=auto: cuda when present


def _rebuild(data: dict, run_dir: Path, device: torch.device) -> LoadedPolicy:
    """The frozen modules of a checked ``policy.pt`` payload, with its warm-start prior (``q_prior``), if any."""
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
                q = StateActionMLP(
                    sig["observation_dim"],
                    sig["action_dim"],
                    net["hidden"],
                    net["activation"],
                    bool(net.get("critic_layer_norm", False)),
                )  # absent in files older than the key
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
    gpi_prior = tuple(SuccessorCritics.from_payload(d, device) for d in data.get("gpi_prior", ()))  # v2, gpi_init
    return LoadedPolicy(
        algo=data["algo"],
        alpha=float(data["alpha"]),
        gamma=float(data["gamma"]),
        signature=sig,
        env=data["env"],
        subreward=data["subreward"],
        frames=int(data["frames"]),
        path=run_dir,
        device=device,
        actor=actor,
        q_nets=q_nets,
        prior=prior,
        prior_weight=float(data.get("q_prior_weight", 1.0)),
        prior_coefs=tuple(float(c) for c in data.get("q_prior_coefs", ())),
        source=data,
        gpi_prior=gpi_prior,
    )
