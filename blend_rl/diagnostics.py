"""Diagnostics of blending studies: what the shaping term, the log-policy reward, the warm start and an oracle
potential hand a learner, and how hard each learner's critic target is to fit.

``python -m blend_rl.diagnostics <name> ...`` (``--help`` per name); the studies' READMEs (``studies/``) give the
exact commands whose output is in ``docs/results/``.

* ``critic-loss ROOT``: per mode of a study folder (a sweep of single-mode jobs or blend runs), TensorBoard's
  ``pretrain/loss_qvalue`` (its last value) and ``train/loss_qvalue`` (mean over the online phase) per seed, and
  the reward the learner trains on (``shaping/reward_mean``) next to the raw reward of the same replay batches
  (``shaping/reward_raw_mean``), first and last logged point. Shaping changes the critic's regression target
  (``Q - Phi`` instead of ``Q``) and nothing else in paired runs, so a higher loss says the shaped target is harder.
* ``td-phases LABEL=PATTERN ...``: ``train/loss_qvalue`` averaged over phases of the online frames per learner
  (``PATTERN`` with ``{s}`` for the seed).
* ``shaping-term``: along episodes played by a reference policy (deterministic) in the training env of ``value``
  shaping with the given sub-policies: the raw reward, ``Phi = sum_i V_i`` and the term ``gamma Phi(s') - Phi(s)``;
  and, the reference's own soft value ``V`` standing in for the task's ``V*``, how much of ``V`` ``Phi`` explains.
* ``log-policy-term``: on transitions (the run's demonstrations, or the reference policy's episodes) the
  ``log_policy`` reward, each sub-policy's ``alpha log pi_i`` against its own soft advantage ``Q_i - V_i``, and the
  ``advantage`` reward ``sum_i (Q_i - V_i)`` against the value-shaped reward.
* ``q-init-term``: the warm start ``Q_prior = sum_i Q_i`` against the reference's critics ``Q`` along its episodes:
  spreads, correlation, the action ranking within a state (Spearman) and the direction the actor is pushed
  (cosine of ``grad_a Q`` and ``grad_a Q_prior``).
* ``oracle-term``: the reference's soft Bellman residual ``r + gamma (1 - terminated) V(s') - Q(s, a)`` where
  other players (run folders, sampling as they trained) go: is an oracle potential right off its own states?

The env-based diagnostics take the experiment's config (``--experiment`` plus ``--set key=value`` overrides) and
SAC run folders (``policy.pt``); every random draw is seeded (``--env-seed``, ``torch.manual_seed(0)``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from blend_rl.errors import BlendError

CONF = Path(__file__).resolve().parents[1] / "conf"


# --------------------------------------------------------------------------------------------------------------
# TensorBoard: critic losses per mode
# --------------------------------------------------------------------------------------------------------------


def scalars(folder: str | Path) -> dict[str, list[tuple[int, float]]]:
    """Every TensorBoard scalar of the run in ``folder``: ``{tag: [(step, value)]}`` (empty: no event file)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    acc.Reload()
    return {t: [(e.step, e.value) for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}


def study_learners(root: str | Path) -> dict[str, dict[int, Path]]:
    """``{mode: {seed: folder}}``: the folder holding each (seed, mode) learner's own TensorBoard events below
    ``root`` (a single-mode neural run's own folder; a blend run's ``modes/<mode>``). Zero-shot modes, which
    train nothing, and sub-policy runs are left out; a (seed, mode) met twice keeps the first."""
    from blend_rl.report import ZERO_SHOT, _ordered_modes, _resolve_run_folder, collect_runs

    root = Path(root)
    out: dict[str, dict[int, Path]] = {}
    for run in collect_runs(root):
        if run.subreward:
            continue
        for mode in run.modes:
            if mode in ZERO_SHOT:
                continue
            nested = (run.metrics.get("runs") or {}).get(mode)
            folder = (
                run.run_dir
                if nested is None
                else (_resolve_run_folder(nested, run, root) or run.run_dir / "modes" / mode)
            )
            out.setdefault(mode, {}).setdefault(run.seed, Path(folder))
    return {m: dict(sorted(out[m].items())) for m in _ordered_modes(out)}


def critic_loss(learners: dict[str, dict[int, Path]]) -> str:
    """The critic-loss and reward tables of :mod:`blend_rl.diagnostics` (``critic-loss``) for ``{label: {seed:
    folder}}`` (:func:`study_learners`)."""
    tags = {m: {s: scalars(f) for s, f in per_seed.items() if Path(f).is_dir()} for m, per_seed in learners.items()}
    lines = [
        f"{'mode':16s} {'seeds':10s} {'pre-training end':>18s} {'online mean':>12s}  per seed (pre-training / online)"
    ]
    for mode, per_seed in tags.items():
        got = {
            s: (
                [v for _, v in t["pretrain/loss_qvalue"]][-1] if "pretrain/loss_qvalue" in t else np.nan,
                float(np.mean([v for _, v in t["train/loss_qvalue"]])),
            )
            for s, t in per_seed.items()
            if "train/loss_qvalue" in t
        }
        if not got:
            continue
        pre, onl = np.array([v[0] for v in got.values()]), np.array([v[1] for v in got.values()])
        cells = ", ".join(f"{s}: {p:.3g} / {o:.3g}" for s, (p, o) in got.items())
        lines.append(f"{mode:16s} {','.join(map(str, got)):10s} {np.mean(pre):18.3g} {onl.mean():12.3g}  {cells}")
    if len(lines) == 1:
        raise BlendError(
            "no learner there logged train/loss_qvalue (TensorBoard); give a study folder of neural "
            "runs (logger.backends including tensorboard)"
        )
    lines += ["", f"{'mode':16s} {'reward trained on, first -> last':>34s} {'raw reward, first -> last':>28s}"]
    for mode, per_seed in tags.items():
        runs = [t for t in per_seed.values() if "shaping/reward_mean" in t and "shaping/reward_raw_mean" in t]
        if not runs:
            continue
        first, last = (np.mean([t["shaping/reward_mean"][i][1] for t in runs]) for i in (0, -1))
        raw_first, raw_last = (np.mean([t["shaping/reward_raw_mean"][i][1] for t in runs]) for i in (0, -1))
        lines.append(f"{mode:16s} {first:22.2f} -> {last:6.2f} {raw_first:19.2f} -> {raw_last:6.2f}")
    return "\n".join(lines)


def td_phases(learners: dict[str, str], seeds, phase: int, frames: int) -> str:
    """``train/loss_qvalue`` mean per ``phase`` frames of ``frames`` online frames, per seed and learner
    (``{label: folder pattern with {s}}``), then the mean over the seeds every learner has."""
    if phase <= 0 or frames < phase:
        raise BlendError(f"--phase {phase} --frames {frames}: give 0 < phase <= frames")
    edges = list(range(0, frames + 1, phase))
    head = " ".join(f"{f'{lo / 1000:g}-{hi / 1000:g} k':>9}" for lo, hi in zip(edges, edges[1:], strict=False))
    lines = [
        f"train/loss_qvalue, mean per phase of the online frames; seeds {list(seeds)}",
        f"{'seed':>4} {'learner':<10} {head}",
    ]
    table = {}
    for s in seeds:
        for label, pattern in learners.items():
            folder = Path(pattern.format(s=s))
            points = scalars(folder).get("train/loss_qvalue") if folder.is_dir() else None
            if not points:
                continue
            row = [
                float(np.mean([v for step, v in points if lo < step <= hi] or [np.nan]))
                for lo, hi in zip(edges, edges[1:], strict=False)
            ]
            table[(s, label)] = row
            lines.append(f"{s:>4} {label:<10} " + " ".join(f"{v:>9.2f}" for v in row))
    if not table:
        raise BlendError(f"no folder of {sorted(learners.values())} (seeds {list(seeds)}) logged train/loss_qvalue")
    common = [s for s in seeds if all((s, label) in table for label in learners)]
    for label in learners:
        if common:
            mean = np.mean([table[(s, label)] for s in common], axis=0)
            lines.append(f"{'mean':>4} {label:<10} " + " ".join(f"{v:>9.2f}" for v in mean) + f"  (seeds {common})")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------------------
# played episodes: shaping term, log-policy term, warm start, oracle
# --------------------------------------------------------------------------------------------------------------


def compose(experiment: str, overrides=()):
    """The config of ``python train.py experiment=<experiment> <overrides>`` (composed in-process)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from blend_rl.schema import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return hydra_compose("config", overrides=[f"experiment={experiment}", *overrides])


def _shaped_env_parts(cfg, mode: str, subpolicies: list[str], zero_reward: str | None = None):
    """``(cfg, train-env transforms)`` of ``shaping.modes=[mode]`` with ``subpolicies``, built by the factory the
    runs use."""
    import copy

    from omegaconf import open_dict

    from blend_rl.neural.envs import env_signature, make_env
    from blend_rl.neural.saved_policy import load_policy
    from blend_rl.shaping.factory import make_value_shaping

    cfg = copy.deepcopy(cfg)
    with open_dict(cfg):
        cfg.shaping.modes = [mode]
        cfg.shaping.subpolicies = [str(p) for p in subpolicies]
        cfg.shaping.zero_reward = zero_reward
    probe = make_env(cfg.env)
    sig = env_signature(probe)
    probe.close()
    transforms, _ = make_value_shaping(cfg, env_signature=sig, load_policy=load_policy)
    return cfg, transforms


def _play(cfg, actor, *, transforms=None, episodes: int, env_seed: int, max_steps: int, deterministic: bool):
    """The transitions of ``episodes`` episodes of ``actor`` in the training env of ``cfg`` (one TensorDict)."""
    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from blend_rl.neural.envs import make_env

    env = make_env(cfg.env, seed=env_seed, transforms=transforms)
    rows = []
    kind = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with torch.no_grad(), set_exploration_type(kind):
        for _ in range(episodes):
            rows.append(env.rollout(max_steps, actor, break_when_any_done=True))
    env.close()
    return torch.cat(rows)


def _corr(x, y) -> float:
    return float(np.corrcoef(x, y)[0, 1]) if np.std(x) > 0 and np.std(y) > 0 else float("nan")


def shaping_term(
    cfg, subpolicies: list[str], reference: str, *, episodes: int = 3, env_seed: int = 3, max_steps: int = 2000
) -> str:
    """How large the value-shaping term is next to the reward, and how much of the reference's soft value ``V``
    the potential ``Phi = sum_i V_i`` explains, along the reference policy's episodes (deterministic)."""
    import torch

    from blend_rl.neural.saved_policy import load_policy

    torch.manual_seed(0)
    policy = load_policy(reference)
    cfg, transforms = _shaped_env_parts(cfg, "value", subpolicies)
    k = int(cfg.shaping.n_samples)  # the estimator Phi uses, for V and each V_i too
    v_ref = policy.soft_value(k)
    v_subs = [load_policy(run).soft_value(k) for run in subpolicies]
    td = _play(
        cfg,
        policy.actor,
        transforms=transforms,
        episodes=episodes,
        env_seed=env_seed,
        max_steps=max_steps,
        deterministic=True,
    )
    with torch.no_grad():
        w = v_ref.value(td["observation"]).flatten().numpy()
        vi = np.stack([f.value(td["observation"]).flatten().numpy() for f in v_subs])
    nxt = td["next"]
    r, t, p = (nxt[key].flatten().numpy() for key in ("reward_raw", ("shaping", "term"), ("shaping", "phi")))
    if not np.allclose(vi.sum(0), p, atol=1e-3 * max(1.0, float(np.abs(p).max()))):
        raise BlendError("the env's Phi is not the sum of the sub-policies' V_i: the shaping factory changed?")
    b = np.cov(w, p)[0, 1] / p.var(ddof=1) if p.var() > 0 else float("nan")  # least-squares scale of Phi on V
    explained = (lambda scale: 1 - (w - scale * p).var() / w.var()) if w.var() > 0 else (lambda scale: float("nan"))
    names = [Path(run).name for run in subpolicies]
    return "\n".join(
        [
            f"{len(r)} steps; raw reward mean {r.mean():.2f} std {r.std():.2f} | Phi mean {p.mean():.1f} std "
            f"{p.std():.1f} | shaping term mean {t.mean():.2f} std {t.std():.2f} | corr(term, raw) {_corr(t, r):.2f} | "
            f"shaped reward std {(r + t).std():.2f}",
            f"  reference soft value V std {w.std():.1f} | V - Phi std {(w - p).std():.1f} | corr(V, Phi) "
            f"{_corr(w, p):.2f} | best scale b {b:.2f} removes {explained(b):.0%} of V's variance (b = 1: "
            f"{explained(1.0):.0%})",
            "  "
            + " | ".join(
                f"V_{n} std {x.std():.1f}, corr(V, V_{n}) {_corr(w, x):.2f}" for n, x in zip(names, vi, strict=True)
            ),
        ]
    )


def _stats(x: np.ndarray) -> str:
    return f"median {np.median(x):.2f} mean {x.mean():.2f} 1st percentile {np.percentile(x, 1):.1f}"


def log_policy_term(
    cfg,
    subpolicies: list[str],
    reference: str | None = None,
    *,
    demo_limit: int = 16,
    episodes: int = 3,
    env_seed: int = 3,
    max_steps: int = 2000,
) -> str:
    """The ``log_policy`` reward against its premise ``alpha log pi_i = Q_i - V_i``, and the ``advantage`` reward
    against the value-shaped one, on the run's demonstrations (the first ``demo_limit``, replayed through the
    training env as a run replays them) or, with ``reference``, on that policy's episodes (deterministic)."""

    import torch
    from omegaconf import open_dict

    from blend_rl.neural.saved_policy import load_policy

    torch.manual_seed(0)
    cfg, transforms = _shaped_env_parts(cfg, "log_policy", subpolicies)
    if reference is not None:
        data = _play(
            cfg,
            load_policy(reference).actor,
            transforms=transforms,
            episodes=episodes,
            env_seed=env_seed,
            max_steps=max_steps,
            deterministic=True,
        )
        source = f"{len(data)} transitions of {reference}'s episodes"
    else:
        if not cfg.algo.get("demos"):
            raise BlendError(
                "algo.demos=null: log-policy-term reads the run's demonstrations; give --reference "
                "<run folder> to play that policy's episodes instead"
            )
        from blend_rl.neural.demo_replay import demo_buffer

        with open_dict(cfg):
            cfg.algo.demo_limit = demo_limit
        rb = demo_buffer(cfg, transforms=transforms)
        data = rb.storage.get(slice(0, len(rb)))
        source = f"{len(data)} demonstration transitions"
    obs, act, nxt = data["observation"], data["action"], data["next"]
    shaped, raw = nxt["reward"].flatten().numpy(), nxt["reward_raw"].flatten().numpy()
    lines = [
        f"{source}; raw reward mean {raw.mean():.2f} std {raw.std():.2f} | log_policy reward {_stats(shaped)} "
        f"(min {shaped.min():.0f})"
    ]
    adv_sum, phi, phi_next = 0.0, 0.0, 0.0
    for run in subpolicies:
        policy = load_policy(run)
        value = policy.soft_value(int(cfg.shaping.n_samples))
        with torch.no_grad():
            alpha_logp = (policy.alpha * policy.log_prob(obs, act)).flatten().numpy()
            v = value.value(obs).flatten().numpy()
            adv = policy.q(obs, act).flatten().numpy() - v
            phi, phi_next = phi + v, phi_next + value.value(nxt["observation"]).flatten().numpy()
        adv_sum = adv_sum + adv
        lines.append(
            f"  {Path(run).name}: alpha log pi {_stats(alpha_logp)} | Q - V {_stats(adv)} | "
            f"corr {_corr(alpha_logp, adv):.2f}"
        )
    not_done = 1.0 - nxt["terminated"].flatten().float().numpy()
    value_shaped = raw + float(cfg.algo.gamma) * not_done * phi_next - phi
    lines.append(
        f"  advantage reward sum_i (Q_i - V_i): {_stats(adv_sum)}, std {adv_sum.std():.2f} | value-shaped "
        f"reward {_stats(value_shaped)}, std {value_shaped.std():.2f} | corr(advantage, value-shaped) "
        f"{_corr(adv_sum, value_shaped):.2f} | corr(advantage, raw) {_corr(adv_sum, raw):.2f}"
    )
    return "\n".join(lines)


def q_init_term(
    cfg,
    subpolicies: list[str],
    reference: str,
    *,
    episodes: int = 3,
    env_seed: int = 3,
    max_steps: int = 2000,
    n_actions: int = 32,
) -> str:
    """What the warm start ``Q_prior = sum_i Q_i`` hands the learner, against the reference's critics ``Q`` along
    its episodes (deterministic): spreads and correlation at the played (s, a), the action ranking within a state
    over ``n_actions`` actor samples plus ``n_actions`` uniform actions, and cos(grad_a Q, grad_a Q_prior)."""
    import torch
    from scipy.stats import spearmanr

    from blend_rl.neural.saved_policy import load_policy
    from blend_rl.shaping.baselines import SumQPrior

    torch.manual_seed(0)
    policy = load_policy(reference)
    summed = SumQPrior([load_policy(run) for run in subpolicies])  # the warm start exactly as q_init adds it

    def prior(o, a):
        return summed.add_to(torch.zeros(len(o)), o, a)

    td = _play(cfg, policy.actor, episodes=episodes, env_seed=env_seed, max_steps=max_steps, deterministic=True)
    obs, act = td["observation"], td["action"]
    with torch.no_grad():
        q, qp = policy.q(obs, act).flatten().numpy(), prior(obs, act).flatten().numpy()
    lines = [
        f"{len(q)} steps played by {reference}",
        f"  at the played (s, a): Q std {q.std():.1f} (mean {q.mean():.1f}) | Q_prior std {qp.std():.1f} (mean "
        f"{qp.mean():.1f}) | residual Q - Q_prior std {(q - qp).std():.1f} | corr(Q, Q_prior) {_corr(q, qp):.2f}",
    ]
    low = torch.as_tensor(policy.signature["action_low"], dtype=torch.float32)
    high = torch.as_tensor(policy.signature["action_high"], dtype=torch.float32)
    ranks, near = [], []
    with torch.no_grad():
        for s in obs:
            cands = torch.cat(
                [policy.sample(s[None], n_actions)[:, 0], low + (high - low) * torch.rand(n_actions, len(low))]
            )
            s_rep = s.expand(len(cands), -1)
            qa, qb = policy.q(s_rep, cands).flatten().numpy(), prior(s_rep, cands).flatten().numpy()
            ranks.append(spearmanr(qa, qb).statistic)
            near.append(spearmanr(qa[:n_actions], qb[:n_actions]).statistic)
    ranks, near = np.array(ranks, dtype=float), np.array(near, dtype=float)
    a = act.clone().requires_grad_(True)
    g = torch.autograd.grad(policy.q_differentiable(obs, a).sum(), a)[0]
    a = act.clone().requires_grad_(True)
    gp = torch.autograd.grad(prior(obs, a).sum(), a)[0]
    cos = torch.nn.functional.cosine_similarity(g, gp, dim=-1).numpy()
    lines += [
        f"  action ranking within a state (Spearman, {2 * n_actions} actions: the reference actor's and "
        f"uniform): mean {np.nanmean(ranks):.2f}, median {np.nanmedian(ranks):.2f}, below 0 at "
        f"{np.mean(ranks < 0):.0%} of states; over the actor's {n_actions} alone: mean {np.nanmean(near):.2f}, "
        f"median {np.nanmedian(near):.2f}",
        f"  cos(grad_a Q, grad_a Q_prior) at the played action: mean {cos.mean():.2f}, median "
        f"{np.median(cos):.2f}, > 0 at {np.mean(cos > 0):.0%} of states",
    ]
    return "\n".join(lines)


def oracle_term(
    cfg, oracle: str, players: list[str], *, episodes: int = 3, env_seed: int = 3, max_steps: int = 2000
) -> str:
    """The oracle's soft Bellman residual ``delta = r + gamma (1 - terminated) V(s') - Q(s, a)`` (``V`` by the
    estimator the runs' potential uses) where it plays itself (deterministic) and where each player run goes
    (sampling its actions as it did while training), with ``Phi = V``'s mean and spread on the visited states."""
    import torch

    from blend_rl.neural.saved_policy import load_policy

    ref = load_policy(oracle)
    phi = ref.soft_value(int(cfg.shaping.n_samples))
    lines = []
    for name, player, deterministic in [
        (f"{oracle} (deterministic)", ref, True),
        *((run, load_policy(run), False) for run in players),
    ]:
        torch.manual_seed(0)  # the players' action samples
        td = _play(
            cfg, player.actor, episodes=episodes, env_seed=env_seed, max_steps=max_steps, deterministic=deterministic
        )
        obs, act, nxt = td["observation"], td["action"], td["next"]
        r = nxt["reward"].flatten()
        alive = 1.0 - nxt["terminated"].flatten().float()
        with torch.no_grad():
            v, v_next, q = phi.value(obs).flatten(), phi.value(nxt["observation"]).flatten(), ref.q(obs, act)
        delta = (r + ref.gamma * alive * v_next - q.flatten()).numpy()
        lines.append(
            f"{name}: {len(r)} steps | raw reward std {r.std():.2f} | Phi mean {v.mean():.1f} std "
            f"{v.std():.1f} | soft Bellman residual |delta| mean {np.abs(delta).mean():.2f}, std "
            f"{delta.std():.2f}, 95th percentile of |delta| {np.percentile(np.abs(delta), 95):.2f}"
        )
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------------------------


def _run_folder(path: str) -> str:
    if not (Path(path) / "policy.pt").is_file():
        raise BlendError(
            f"{path}: no policy.pt there; give the folder of a finished neural run (train.py printed "
            f"it as `run folder:`)"
        )
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m blend_rl.diagnostics", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="name", required=True)
    p = sub.add_parser("critic-loss", help="critic TD loss and trained-on reward per mode of a study folder")
    p.add_argument("root", help="a study folder (sweep of single-mode jobs or blend runs)")
    p.add_argument(
        "--extra",
        nargs="*",
        default=[],
        metavar="LABEL=PATTERN",
        help="further learners, e.g. oracle=outputs/oracle/seed{s} (seeds 0-9 tried)",
    )
    p = sub.add_parser("td-phases", help="train/loss_qvalue per phase of the online frames")
    p.add_argument("learners", nargs="+", metavar="LABEL=PATTERN", help="label=folder pattern with {s} for the seed")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--phase", type=int, default=4000, help="frames per phase")
    p.add_argument("--frames", type=int, default=20000, help="online frames of the runs")
    for name, help_ in (
        ("shaping-term", "the value-shaping term along a reference policy's episodes"),
        ("log-policy-term", "the log_policy and advantage rewards against their premises"),
        ("q-init-term", "the warm start sum_i Q_i against a reference's critics"),
        ("oracle-term", "a reference's soft Bellman residual where other players go"),
    ):
        p = sub.add_parser(name, help=help_)
        p.add_argument("--experiment", required=True, help="the experiment whose training env is played")
        p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="config overrides (train.py's)")
        if name != "oracle-term":
            p.add_argument("--subpolicies", nargs="+", required=True, help="the sub-policy run folders")
        p.add_argument(
            "--reference",
            required=name != "log-policy-term",
            help="run folder of the reference (oracle) policy"
            + ("; without it the run's demonstrations are used" if name == "log-policy-term" else ""),
        )
        if name == "oracle-term":
            p.add_argument("--players", nargs="*", default=[], help="run folders whose final policies play")
        p.add_argument("--episodes", type=int, default=3)
        p.add_argument("--env-seed", type=int, default=3)
        p.add_argument("--max-steps", type=int, default=2000, help="steps per episode at most")
    args = parser.parse_args(argv)
    try:
        if args.name == "critic-loss":
            learners = study_learners(args.root)
            for spec in args.extra:
                label, _, pattern = spec.partition("=")
                learners[label] = {s: Path(pattern.format(s=s)) for s in range(10)}
            print(critic_loss(learners))
        elif args.name == "td-phases":
            bad = [s for s in args.learners if "=" not in s]
            if bad:
                parser.error(f"{bad}: give each learner as label=folder pattern (with {{s}} for the seed)")
            print(td_phases(dict(s.split("=", 1) for s in args.learners), args.seeds, args.phase, args.frames))
        else:
            cfg = compose(args.experiment, args.set)
            play = {"episodes": args.episodes, "env_seed": args.env_seed, "max_steps": args.max_steps}
            ref = None if args.reference is None else _run_folder(args.reference)
            subs = [_run_folder(s) for s in getattr(args, "subpolicies", [])]
            if args.name == "shaping-term":
                print(shaping_term(cfg, subs, ref, **play))
            elif args.name == "log-policy-term":
                print(log_policy_term(cfg, subs, ref, **play))
            elif args.name == "q-init-term":
                print(q_init_term(cfg, subs, ref, **play))
            else:
                print(oracle_term(cfg, ref, [_run_folder(p) for p in args.players], **play))
    except BlendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
