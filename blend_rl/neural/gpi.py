"""Generalised policy improvement over neural sub-policies: successor critics learned by soft policy evaluation.

GPI (Barreto et al. 2017; max-ent: Hunt et al. 2019) acts by ``argmax_a max_i Q^{pi_i}_r(s, a)``: every sub-policy
evaluated on the **task** reward ``r = sum_j r_j``. A sub-policy's own critic is its value on its own sub-reward
only, so every frozen sub-policy ``pi_i`` gets new critics here, one per sub-reward (the cumulants ``c_j``, the
groups of ``env.subrewards``) and one for its entropy term, as the tabular evaluation does
(:mod:`blend_rl.tabular.policy_eval`):

* ``Psi_ij(s, a) <- c_j + gamma (1 - terminated) E_{a' ~ pi_i(s')}[Psi_ij'(s', a')]`` (plain, no entropy term);
* ``H_i(s, a) <- gamma (1 - terminated) E_{a' ~ pi_i(s')}[H_i'(s', a') - alpha_i log pi_i(a'|s')]``;

(primes: the target networks). The max-ent task value is then ``Q^{pi_i}_r = sum_j Psi_ij + H_i``: the entropy
bonus counted **once**, whatever the split of the reward (a sum of soft values would count it once per sub-reward).
Evaluation is off-policy: the transitions come from a replay of the task env (the reward terms are in every
transition, ``("next", "reward_terms", <term>)``), collected by the sub-policies themselves, each driving its share
of the frames (so the data cover where each sub-policy goes). Time-outs are bootstrapped (``terminated`` only), as
the learners do. Soft-Q sub-policies: the expectation over ``a'`` is exact (``softmax(Q_i / alpha_i)``); SAC ones:
``n_samples`` actions per next state. One critic (no twin: evaluation has no max to over-estimate), a Polyak target
network, Adam; deterministic given the seed, and the run's own random stream is left as it was (``fork_rng``).

:func:`make_gpi_policy` is what ``shaping=gpi`` runs (:mod:`blend_rl.experiments.neural`): load the sub-policies
(checked like every load), collect ``shaping.gpi_frames`` frames, fit ``shaping.gpi_steps`` updates, and return the
:class:`~blend_rl.shaping.baselines.GPIPolicy` with what it cost. :func:`make_gpi_prior` fits the same critics for
the warm start ``shaping=gpi_init`` (:class:`~blend_rl.shaping.baselines.GPIPrior`: the learner's critic is
``max_i Q^{pi_i}_r`` plus a residual, as in ``q_init``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDictBase

from blend_rl.neural.envs import TERMS_KEY, env_terms
from blend_rl.neural.networks import SuccessorCritics
from blend_rl.shaping.values import log_policy
from blend_rl.versioned import FileFormat

__all__ = [
    "SuccessorCritics",
    "Transitions",
    "collect_transitions",
    "cumulant_weights",
    "fit_successor_critics",
    "make_gpi_policy",
    "make_gpi_prior",
]


@dataclass
class Transitions:
    """Flat off-policy data: ``obs (N, d)``, ``action (N,)`` indices or ``(N, d_a)``, ``cumulants (N, C)``,
    ``next_obs (N, d)``, ``terminated (N,)`` bool."""

    obs: torch.Tensor
    action: torch.Tensor
    cumulants: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    names: list[str] = field(default_factory=list)  # the cumulants' names (sub-rewards)

    def __len__(self) -> int:
        return int(self.obs.shape[0])


def cumulant_weights(env_cfg) -> tuple[list[str], torch.Tensor]:
    """``(names, (C, T) weights)``: the sub-rewards of ``env.subrewards`` as weights over :func:`env_terms`."""
    from omegaconf import OmegaConf

    from blend_rl.neural.envs import subreward_weights

    subreward_weights(env_cfg)  # checks that the split is a partition of the reward
    split = OmegaConf.to_container(env_cfg.subrewards) if env_cfg.get("subrewards") is not None else {}
    if not split:
        raise ValueError(
            f"shaping=gpi evaluates every sub-policy on every sub-reward, but env {env_cfg.name} "
            "defines no env.subrewards; give the env its sub-reward split (conf/env/<env>.yaml)"
        )
    terms = list(env_terms(env_cfg))
    w = torch.tensor([[float(group.get(t, 0.0)) for t in terms] for group in split.values()], dtype=torch.float32)
    return list(split), w


class _Behaviour:
    """Act by sampling a frozen sub-policy (what collects its share of the evaluation data)."""

    def __init__(self, policy, key: str = "observation"):
        self.policy, self.key = policy, key

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td.set("action", self.policy.sample(td.get(self.key), 1)[0])
        return td


def collect_transitions(env_cfg, policies, frames: int, *, seed: int, chunk: int | None = None) -> Transitions:
    """``frames`` transitions of the task env (``env_cfg``), the sub-policies driving it in turn.

    Each sub-policy in turn drives episodes of up to ``chunk`` steps (default: the env's time limit) until
    ``frames`` are collected. Reward terms become the cumulants of :func:`cumulant_weights`.
    """
    from blend_rl.neural.envs import make_env, time_limit

    names, w = cumulant_weights(env_cfg)
    terms = list(env_terms(env_cfg))
    env = make_env(env_cfg, seed=int(seed))
    parts = []
    try:
        chunk = int(chunk or time_limit(env))
        done, turn = 0, 0
        while done < frames:
            steps = min(chunk, frames - done)
            td = env.rollout(steps, _Behaviour(policies[turn % len(policies)]), break_when_any_done=False)
            parts.append(td.reshape(-1))
            done += int(td.numel())
            turn += 1
    finally:
        env.close()
    data = torch.cat(parts) if len(parts) > 1 else parts[0]
    raw = torch.cat([data.get(("next", TERMS_KEY, t)).reshape(-1, 1) for t in terms], dim=-1)  # (N, T)
    return Transitions(
        obs=data.get("observation").float(),
        action=data.get("action"),
        cumulants=raw @ w.T,
        next_obs=data.get(("next", "observation")).float(),
        terminated=data.get(("next", "terminated")).reshape(-1).bool(),
        names=names,
    )


def check_policies(policies, gamma: float) -> float:
    """One line refusing what GPI cannot compose; returns the common temperature."""
    policies = list(policies)
    if not policies:
        raise ValueError("shaping=gpi needs at least one sub-policy: list their run folders in shaping.subpolicies")
    if len({p.discrete for p in policies}) != 1:
        raise ValueError("shaping=gpi composes sub-policies of one kind (all SAC or all soft-Q); got both")
    gammas = [float(p.gamma) for p in policies]
    if any(abs(g - gamma) > 1e-12 for g in gammas):
        raise ValueError(
            f"shaping=gpi evaluates at gamma={gamma:g}, but the sub-policies were trained with "
            f"gamma={gammas}: train them at the learner's discount (algo.gamma)"
        )
    alphas = [float(p.alpha) for p in policies]
    if any(abs(a - alphas[0]) > 1e-6 * max(1.0, abs(alphas[0])) for a in alphas):
        raise ValueError(
            f"shaping=gpi compares max-ent values at one temperature, but the sub-policies were "
            f"trained at alpha={alphas}: train them at one fixed algo.alpha (algo.learn_alpha=false)"
        )
    return alphas[0]


@torch.no_grad()
def _targets(policy, target: SuccessorCritics, batch: dict, gamma: float, n_samples: int) -> torch.Tensor:
    """``(C + 1, B)`` soft policy-evaluation targets of ``policy`` (see the module docstring)."""
    nxt, c = batch["next_obs"], batch["cumulants"].T  # c: (C, B)
    cont = gamma * (~batch["terminated"]).to(c.dtype)  # (B,)
    alpha = float(policy.alpha)
    if target.discrete:
        logp = log_policy(policy.q_all(nxt), alpha)  # (B, A)
        pi = logp.exp()
        q = target.all_actions(nxt)  # (C + 1, B, A)
        v = (pi * q).sum(-1)  # (C + 1, B)
        v[-1] = v[-1] - alpha * (pi * logp).sum(-1)
    else:
        a = policy.sample(nxt, n_samples)  # (M, B, d_a)
        logp = policy.log_prob(nxt, a)  # (M, B)
        q = target(nxt.unsqueeze(0).expand(n_samples, *nxt.shape), a)  # (C + 1, M, B)
        q[-1] = q[-1] - alpha * logp
        v = q.mean(1)
    y = cont * v
    y[:-1] += c
    return y


def fit_successor_critics(
    policies,
    data: Transitions,
    *,
    gamma: float,
    steps: int,
    batch_size: int = 256,
    hidden: Sequence[int] = (64, 64),
    activation: str = "relu",
    lr: float = 1e-3,
    tau: float = 0.01,
    n_samples: int = 4,
    seed: int = 0,
    device: str | torch.device = "cpu",
) -> tuple[list[SuccessorCritics], dict]:
    """Soft policy evaluation of every frozen sub-policy on every cumulant of ``data`` (``steps`` Adam updates
    each); returns the frozen critics (one :class:`SuccessorCritics` per policy) and ``{"loss": [...]}`` (the last
    update's mean squared TD error per policy)."""
    policies = list(policies)
    check_policies(policies, gamma)
    if steps < 1 or batch_size < 1 or len(data) < 1:
        raise ValueError(
            f"shaping=gpi needs gpi_steps >= 1, a batch >= 1 and data; got steps={steps}, "
            f"batch_size={batch_size}, {len(data)} transitions (shaping.gpi_frames)"
        )
    sig = policies[0].signature
    device = torch.device(device)
    tensors = {k: getattr(data, k).to(device) for k in ("obs", "action", "cumulants", "next_obs", "terminated")}
    n, C = len(data), data.cumulants.shape[-1]
    critics, losses = [], []
    with torch.random.fork_rng(devices=[]):  # the run's own stream goes on as if GPI had drawn nothing
        torch.manual_seed(int(seed))
        for policy in policies:
            online = SuccessorCritics(sig, C, hidden, activation, alpha=policy.alpha).to(device)
            target = copy.deepcopy(online).requires_grad_(False)
            opt = torch.optim.Adam(online.parameters(), lr=lr)
            last = math.nan
            for _ in range(int(steps)):
                idx = torch.randint(0, n, (min(int(batch_size), n),), device=device)
                batch = {k: v[idx] for k, v in tensors.items()}
                y = _targets(policy, target, batch, gamma, n_samples)
                loss = ((online(batch["obs"], batch["action"]) - y) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                with torch.no_grad():
                    for p, pt in zip(online.parameters(), target.parameters()):
                        pt.lerp_(p, tau)
                last = float(loss.detach())
            critics.append(online.eval().requires_grad_(False))
            losses.append(last)
    return critics, {"loss": losses}


def _checked_setup(cfg, mode: str) -> tuple[int, int]:
    """What ``gpi`` and ``gpi_init`` refuse before any loading; returns ``(frames, steps)``."""
    sh = cfg.shaping
    if cfg.env.get("subreward") is not None:
        raise ValueError(
            f"shaping={mode} acts on the task reward, but env.subreward={cfg.env.subreward}: drop it "
            "(env.subreward=null)"
        )
    frames, steps = int(sh.get("gpi_frames", 2000)), int(sh.get("gpi_steps", 2000))
    if frames < 1 or steps < 1:
        raise ValueError(f"shaping.gpi_frames={frames} and shaping.gpi_steps={steps} must both be >= 1")
    cumulant_weights(cfg.env)  # refuses an env without a sub-reward split before any loading
    return frames, steps


def _fit(cfg, policies, frames: int, steps: int, device) -> tuple[list[SuccessorCritics], dict]:
    """Collect ``frames`` frames with the sub-policies and fit their successor critics (``steps`` updates each)."""
    sh, algo = cfg.shaping, cfg.algo
    check_policies(policies, float(algo.gamma))
    seed = int(cfg.seed)
    data = collect_transitions(cfg.env, policies, frames, seed=seed + 20_000)  # apart from train / eval seeds
    critics, stats = fit_successor_critics(
        policies,
        data,
        gamma=float(algo.gamma),
        steps=steps,
        batch_size=int(sh.get("gpi_batch_size", 256)),
        hidden=list(sh.get("gpi_hidden", [64, 64])),
        activation=str(algo.get("activation", "relu")),
        lr=float(sh.get("gpi_lr", 1e-3)),
        tau=float(sh.get("gpi_tau", 0.01)),
        n_samples=int(sh.get("n_samples", 4)),
        seed=seed,
        device=device,
    )
    return critics, {
        "frames": len(data),
        "updates": steps * len(policies),
        "loss": stats["loss"],
        "cumulants": data.names,
    }


def make_gpi_policy(cfg, env_signature: dict, device: str = "cpu"):
    """``shaping=gpi``: load ``shaping.subpolicies``, collect ``shaping.gpi_frames`` frames of the task env, fit
    the successor critics (``shaping.gpi_steps`` updates each) and return ``(GPIPolicy, cost)``, ``cost`` being
    ``{"frames", "updates", "loss", "cumulants"}``."""
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.shaping.baselines import GPIPolicy
    from blend_rl.shaping.factory import load_subpolicies

    frames, steps = _checked_setup(cfg, "gpi")
    policies = load_subpolicies(cfg, env_signature=env_signature, load_policy=load_policy, device=device)
    critics, cost = _fit(cfg, policies, frames, steps, device)
    return GPIPolicy(policies, critics, n_candidates=int(cfg.shaping.get("n_samples", 4))), cost


GPI_CRITICS_FILE = "gpi_critics.pt"  # a gpi_init run's fitted prior: what its resume reads instead of refitting
GPI_CRITICS_FORMAT = FileFormat(
    "blend_rl.gpi_critics",
    1,
    what="gpi_init successor critics",
    fix="start the run again in a new folder (its critics are fitted at the start)",
)


def make_gpi_prior(cfg, env_signature: dict, run_dir, device: str = "cpu"):
    """``shaping=gpi_init``: the learner's critic prior ``max_i Q^{pi_i}_r``
    (:class:`~blend_rl.shaping.baselines.GPIPrior`) and its cost ``{"frames", "updates", "loss", "cumulants"}``.

    The successor critics are fitted as for ``gpi`` (:func:`make_gpi_policy`), with every random stream of the run
    (torch, numpy, python) left as it was: the learner draws the same numbers as the unshaped learner of its
    seed. They are written to ``<run>/gpi_critics.pt``; a resumed run (``resume=<run>``) reads them back from
    there, so it continues on the very prior it started with. ``shaping.prior_fade`` fades it as for ``q_init``.
    """
    from blend_rl.neural.checkpoint import capture_rng, load_policy, restore_rng
    from blend_rl.shaping.baselines import GPIPrior
    from blend_rl.shaping.factory import check_neural_options, check_prior_fade, load_subpolicies

    check_neural_options(cfg.shaping)
    frames, steps = _checked_setup(cfg, "gpi_init")
    fade = check_prior_fade(cfg)
    runs = [str(r) for r in (cfg.shaping.get("subpolicies") or [])]
    path = Path(run_dir) / GPI_CRITICS_FILE
    if cfg.get("resume") and path.is_file():
        data = GPI_CRITICS_FORMAT.load(path)
        if data.get("subpolicies") != runs:
            raise ValueError(
                f"{path} holds the critics of the sub-policies {data.get('subpolicies')}, this run names {runs}: "
                "resume the run with its own shaping.subpolicies, or start a new run in another folder"
            )
        critics = [SuccessorCritics.from_payload(d, device) for d in data["critics"]]
        return GPIPrior(critics, fade=fade), dict(data["cost"])
    policies = load_subpolicies(cfg, env_signature=env_signature, load_policy=load_policy, device=device)
    rng = capture_rng()
    cuda = [torch.device(device).index or 0] if torch.device(device).type == "cuda" else []
    try:
        with torch.random.fork_rng(devices=cuda):
            critics, cost = _fit(cfg, policies, frames, steps, device)
    finally:
        restore_rng(rng)  # the env rollouts drew from the global generators: the run goes on as without them
    GPI_CRITICS_FORMAT.save({"subpolicies": runs, "critics": [c.payload() for c in critics], "cost": cost}, path)
    return GPIPrior(critics, fade=fade), cost
