"""``experiment=taxi_blend``: sub-policies on each sub-reward, then the composite task under every shaping mode.

Read top to bottom:

1. build the exact Taxi model and check the sub-reward split sums to the reward;
2. get the sub-policies: load them from ``shaping.subpolicies_from`` (another run's ``subpolicies.pt``) or train
   them (plus a zero-reward learner whose
   soft values are the entropy bonus alone, for ``value_corrected``);
3. train one composite learner per learning mode, all at once, with the same seed; every ``eval_every`` steps the
   greedy policy of each is evaluated *exactly* (expected undiscounted return over the start distribution under the
   time limit) on the full reward; zero-shot modes are evaluated once;
4. write ``metrics.json``, ``curves.csv``, the Q-tables and TensorBoard scalars into the run folder.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from blend_rl.config import ShapingConfig
from blend_rl.curves import summarize
from blend_rl.envs.taxi import SubRewards, build_taxi_model
from blend_rl.logging import Logger
from blend_rl.run_folder import stop_requested, write_results
from blend_rl.shaping.modes import CORRECTABLE, WEIGHTED, needs
from blend_rl.shaping.potentials import (
    LEARNING_MODES,
    ZERO_SHOT_MODES,
    check_fade,
    check_modes,
    check_weights,
    composite_specs,
    plain_spec,
    potential,
    stack_specs,
    zero_shot_q,
)
from blend_rl.shaping.values import soft_value
from blend_rl.tabular.algos import make_tabular_algo
from blend_rl.tabular.evaluation import greedy, optimal_return, policy_return
from blend_rl.tabular.soft_vi import soft_value_iteration
from blend_rl.tabular.store import (
    SUBPOLICY_FILE,
    SubPolicies,
    SubPolicyError,
    load_subpolicies,
    save_composite,
    subpolicy_signature,
)

log = logging.getLogger(__name__)


def make_model(env_cfg, device="cpu"):
    """The exact model for ``cfg.env`` (tabular envs only)."""
    if env_cfg.kind != "taxi":
        raise ValueError(f"env.kind={env_cfg.kind!r} has no tabular model; tabular experiments take env.kind=taxi")
    return build_taxi_model(env_cfg.rainy_probability, env_cfg.wall_penalty, env_cfg.time_limit, device=device)


class Preempted(Exception):
    """SIGTERM / Ctrl-C came: :func:`blend` stopped after the stage under way (``args[0]``) saved what it could."""


@dataclass
class BlendResult:
    """What :func:`blend` learned for each seed: eval points, a curve per (seed, mode), tables."""

    x: np.ndarray  # evaluation points (env steps per learner, or iterations)
    curves: dict  # (seed, mode) -> returns at x
    subpolicies: dict  # seed -> SubPolicies (absent when no mode needs them)
    q: dict  # (seed, learning mode) -> final (S, A) table
    rates: list  # (x, samples per second) during composite training


def blend(
    cfg: DictConfig,
    model,
    split: SubRewards,
    algo,
    seeds,
    modes,
    *,
    loaded: SubPolicies | None = None,
    bar=None,
    on_eval=None,
    on_subpolicies=None,
    stop=None,
) -> BlendResult:
    """Train sub-policies (unless ``loaded``) and composite learners for every seed and mode, all at once.

    Each seed has its own random stream, shared by all its learners; a seed's results do not depend on which other
    seeds or modes are in the batch, so a benchmark batching ten seeds reproduces ten single runs exactly.
    ``on_eval(x, returns)`` receives each evaluation, returns ``(n_seeds, n_learning_modes)``. ``loaded`` is one
    :class:`SubPolicies` for every seed, or a ``{seed: SubPolicies}`` dict.
    ``on_subpolicies(subs)`` receives the sub-policies as soon as they are trained (a run saves them then);
    when ``stop()`` turns true, :class:`Preempted` is raised after the sub-policy stage or at the next composite
    evaluation.
    """
    seeds = [int(s) for s in seeds]
    sh = cfg.shaping
    correction = bool(sh.get("entropy_correction", False))
    fade = check_fade(sh.get("scale_fade"))
    full = model.reward()
    learning = [m for m in modes if m in LEARNING_MODES]
    S, A, T = model.n_states, model.n_actions, len(model.term_names)
    subs: dict = {}
    if any(m != "none" for m in modes):
        if loaded is not None:
            subs = dict(loaded) if isinstance(loaded, dict) else {seed: loaded for seed in seeds}
        else:
            if bar is not None:
                bar.set_postfix_str("sub-policies")
            log.info(
                "training the sub-policies (%s; %s)",
                ", ".join(split.names),
                f"{algo.subpolicy_budget} steps" if algo.x_unit == "steps" else "iterated to convergence",
            )
            split_w = torch.tensor(split.weight_matrix(model.term_names), dtype=torch.float64)
            w = torch.cat([split_w, torch.zeros(1, T, dtype=torch.float64)])  # + the zero reward (entropy alone)
            n = w.shape[0]
            spec = plain_spec(w.repeat(len(seeds), 1), S, A, algo.gamma)
            row_seeds = np.repeat(seeds, n)
            progress = (
                (lambda k: bar.update(k * spec.n_learners)) if bar is not None and algo.x_unit == "steps" else None
            )
            # every sub-policy is also evaluated on every sub-reward (the cumulants of GPI), when a mode needs it
            cumulants = (
                split_w.expand(spec.n_learners, *split_w.shape) if any(needs(m, "evaluations") for m in modes) else None
            )
            q = algo.subpolicies(spec, row_seeds, progress=progress, cumulants=cumulants)
            q = q.double().reshape(len(seeds), n, S, A)
            evals = None if algo.evaluations is None else algo.evaluations.double().reshape(len(seeds), n, n, S, A)
            env_info = {
                "config": OmegaConf.to_container(cfg.env, resolve=True),
                "signature": subpolicy_signature(model, split),
            }
            start = getattr(algo, "subpolicy_start", "env")
            for i, seed in enumerate(seeds):
                subs[seed] = SubPolicies(
                    names=split.names,
                    q=q[i, :-1],
                    zero_q=q[i, -1],
                    alpha=algo.alpha,
                    gamma=algo.gamma,
                    algo=algo.name,
                    steps=algo.subpolicy_budget,
                    env=env_info,
                    evals=None if evals is None else evals[i, :-1],
                    start=start,
                )
            if on_subpolicies is not None:
                on_subpolicies(subs)
    if stop is not None and stop():
        raise Preempted("sub-policies")
    curves, tables, rates, xs, ys = {}, {}, [], [], []
    if learning:
        ones = torch.ones(T, dtype=torch.float64)
        dummy = torch.zeros(1, S, A, dtype=torch.float64)
        beta = check_weights(sh.get("weights"), len(split.names))
        parts = [
            composite_specs(
                learning,
                ones,
                subs[s].q if subs else dummy,
                subs[s].zero_q if subs else None,
                algo.alpha,
                algo.gamma,
                weights=beta,
                entropy_correction=correction,
                scale_fade=fade,
                evals=subs[s].evals if subs else None,
            )
            for s in seeds
        ]
        spec, q0 = stack_specs([p[0] for p in parts]), torch.cat([p[1] for p in parts])
        t0 = time.perf_counter()

        def evaluate(x: int, q: torch.Tensor) -> None:
            if stop is not None and stop():
                raise Preempted("composite")
            ret = policy_return(model, full, greedy(q.to(model.prob.device))).cpu().numpy()
            xs.append(x)
            ys.append(ret.reshape(len(seeds), len(learning)))
            if x > 0:
                rates.append((x, x * spec.n_learners / (time.perf_counter() - t0)))
            if on_eval is not None:
                on_eval(x, ys[-1])

        if bar is not None:
            bar.set_postfix_str("composite: " + ",".join(learning))
        scale = spec.n_learners if algo.x_unit == "steps" else 1
        q_final = algo.composite(
            spec,
            q0,
            np.repeat(seeds, len(learning)),
            evaluate,
            progress=(lambda k: bar.update(k * scale)) if bar is not None else None,
        )
        q_final = q_final.reshape(len(seeds), len(learning), S, A)
        for i, seed in enumerate(seeds):
            for j, mode in enumerate(learning):
                curves[seed, mode] = np.array([y[i, j] for y in ys])
                tables[seed, mode] = q_final[i, j]
    x = np.asarray(xs if xs else [0, algo.composite_budget])
    for mode in (m for m in modes if m in ZERO_SHOT_MODES):
        for seed in seeds:
            table = zero_shot_q(mode, subs[seed].q, subs[seed].zero_q, subs[seed].evals, correction)
            ret = policy_return(model, full, greedy(table.to(model.prob.device))[None]).item()
            curves[seed, mode] = np.full(len(x), ret)
    return BlendResult(x=x, curves=curves, subpolicies=subs, q=tables, rates=rates)


NEURAL_GPI_KEYS = ("gpi_frames", "gpi_steps", "gpi_batch_size", "gpi_hidden", "gpi_lr", "gpi_tau")


def check_options(sh, modes) -> None:
    """Refuse shaping options that no selected mode reads (they would silently do nothing)."""
    defaults = ShapingConfig()
    changed = [
        f"shaping.{k}={_plain(sh.get(k))}"
        for k in NEURAL_GPI_KEYS
        if k in sh and _plain(sh.get(k)) != getattr(defaults, k)
    ]
    if changed:
        raise ValueError(
            f"{', '.join(changed)}: neural GPI options only (its successor critics); tabular gpi evaluates the "
            "sub-policies exactly (soft VI) or by tables learned beside them (soft Q), so they would do nothing: "
            "drop them on a tabular run"
        )
    check_fade(sh.get("scale_fade"))
    for key, claim in (("weights", WEIGHTED), ("scale_fade", WEIGHTED)):
        if sh.get(key) is not None and not any(m in claim for m in modes):
            raise ValueError(
                f"shaping.{key}={list(sh.get(key))} applies to the potentials {list(claim)}, but "
                f"shaping.modes={list(modes)}: add one of them, or drop shaping.{key} (null)"
            )
    if sh.get("entropy_correction") and not any(m in CORRECTABLE for m in modes):
        raise ValueError(
            f"shaping.entropy_correction=true corrects {list(CORRECTABLE)}, but shaping.modes="
            f"{list(modes)}: add one of them, or set shaping.entropy_correction=false"
        )


def _plain(value):
    """A config value as plain Python (a ListConfig becomes a list), to compare with the schema default."""
    return OmegaConf.to_container(value) if OmegaConf.is_config(value) else value


def run_taxi_blend(cfg: DictConfig, run_dir: str | Path) -> dict:
    """Run the experiment described by ``cfg`` into ``run_dir``; returns the ``metrics.json`` content."""
    modes = check_modes(cfg.shaping.modes)
    if cfg.shaping.get("prior_fade") is not None:
        raise ValueError(
            "shaping.prior_fade fades a neural warm start (runner=neural); the tabular q_init "
            "initialises the table from sum_i Q_i once, so there is nothing to fade: drop the key"
        )
    check_options(cfg.shaping, modes)
    model = make_model(cfg.env, cfg.device)
    split = SubRewards(OmegaConf.to_container(cfg.env.subrewards), model)
    check_weights(cfg.shaping.get("weights"), len(split.names))
    algo = make_tabular_algo(cfg.algo, model)
    optimal = optimal_return(model, model.reward())
    loaded = None
    run_dir = Path(run_dir)
    needs_subs = any(m != "none" for m in modes)
    source = cfg.shaping.get("subpolicies_from")
    if source is not None and needs_subs:
        loaded = load_subpolicies(
            source,
            names=split.names,
            signature=subpolicy_signature(model, split),
            alpha=algo.alpha,
            gamma=algo.gamma,
            env_config=OmegaConf.to_container(cfg.env),
        )
    elif cfg.get("resume") and needs_subs and (run_dir / SUBPOLICY_FILE).is_file():
        loaded = _own_subpolicies(run_dir, split, model, algo)
    if cfg.get("resume") and (run_dir / "metrics.json").is_file():
        done = json.loads((run_dir / "metrics.json").read_text())
        if (
            done.get("budget") == algo.composite_budget
            and list(done.get("modes", {})) == list(modes)
            and (
                not needs_subs
                or algo.x_unit != "steps"
                or (done.get("subpolicies") or {}).get("steps") == algo.subpolicy_budget
            )
        ):
            log.warning(
                "resume=%s: the run is complete at this budget (algo.%s=%d); nothing to do",
                run_dir,
                "steps" if algo.x_unit == "steps" else "iterations",
                algo.composite_budget,
            )
            return done
    logger = Logger.from_config(run_dir, cfg.logger)
    learning = [m for m in modes if m in LEARNING_MODES]
    total = algo.composite_budget * (len(learning) if algo.x_unit == "steps" else min(len(learning), 1))
    if loaded is None and algo.x_unit == "steps" and any(m != "none" for m in modes):
        total += algo.subpolicy_budget * (len(split.names) + 1)
    bar = tqdm(total=total, unit=algo.x_unit[:-1], disable=not cfg.progress, desc="taxi_blend", dynamic_ncols=True)
    t_start = time.perf_counter()

    def log_eval(x, returns):
        for mode, r in zip(learning, returns[0]):
            logger.scalar(f"eval/return/{mode}", r, x)
            logger.scalar(f"eval/return_frac/{mode}", r / abs(optimal), x)

    def save_subpolicies(subs):  # at once: a kill or SIGTERM later does not lose them (resume reuses them)
        subs[int(cfg.seed)].save(run_dir)

    try:
        result = blend(
            cfg,
            model,
            split,
            algo,
            [int(cfg.seed)],
            modes,
            loaded=loaded,
            bar=bar,
            on_eval=log_eval,
            on_subpolicies=save_subpolicies,
            stop=stop_requested,
        )
    except Preempted as stage:
        bar.close()
        logger.close()
        saved = (run_dir / SUBPOLICY_FILE).is_file() and source is None and needs_subs
        log.warning(
            "stopped during the %s stage%s; continue with resume=%s",
            stage.args[0],
            f" (sub-policies saved in {run_dir / SUBPOLICY_FILE})" if saved else "",
            run_dir,
        )
        return {
            "algo": algo.name,
            "env": cfg.env.name,
            "seed": int(cfg.seed),
            "status": "preempted",
            "stage": stage.args[0],
            "subpolicies_saved": saved,
            "modes": {},
        }
    bar.close()
    source = "trained" if loaded is None or source is None else str(source)
    return write_run(
        run_dir, cfg, model, split, algo, result, int(cfg.seed), modes, source, time.perf_counter() - t_start, logger
    )


def _own_subpolicies(run_dir: Path, split, model, algo) -> SubPolicies | None:
    """The sub-policies a resumed run trained before it stopped, if they fit its config (else None: retrain)."""
    try:
        subs = load_subpolicies(
            run_dir, names=split.names, signature=subpolicy_signature(model, split), alpha=algo.alpha, gamma=algo.gamma
        )
    except SubPolicyError as exc:
        log.warning("resume: not reusing %s (%s); training the sub-policies again", run_dir / SUBPOLICY_FILE, exc)
        return None
    # soft VI iterates to convergence (its budget is the iterations it took); Q-learning's is its step count
    if subs.algo != algo.name or (algo.x_unit == "steps" and int(subs.steps) != int(algo.subpolicy_budget)):
        log.warning(
            "resume: %s holds %s sub-policies of %d steps, this run trains %s ones of %d; training them again",
            run_dir / SUBPOLICY_FILE,
            subs.algo,
            subs.steps,
            algo.name,
            algo.subpolicy_budget,
        )
        return None
    log.info("resume: reusing the sub-policies this run trained (%s)", run_dir / SUBPOLICY_FILE)
    return subs


def write_run(
    run_dir,
    cfg,
    model,
    split,
    algo,
    result: BlendResult,
    seed: int,
    modes,
    source: str,
    elapsed: float,
    logger: Logger | None = None,
) -> dict:
    """Write one seed of ``result`` as a run folder (metrics.json, curves.csv, tables, scalars); returns metrics.

    ``logger`` already holds the live evaluation scalars of a Hydra run; without one (a benchmark writing many seeds
    after the fact) a fresh logger gets the curves too.
    """
    run_dir = Path(run_dir)
    full = model.reward()
    optimal = optimal_return(model, full)
    learning = [m for m in modes if m in LEARNING_MODES]
    live = logger is not None
    logger = logger if live else Logger.from_config(run_dir, cfg.logger)
    if not live:
        for mode in learning:
            for x, r in zip(result.x, result.curves[seed, mode]):
                logger.scalar(f"eval/return/{mode}", r, int(x))
                logger.scalar(f"eval/return_frac/{mode}", r / abs(optimal), int(x))
    rate_tag = "time/steps_per_s" if algo.x_unit == "steps" else "time/iterations_per_s"
    for x, rate in result.rates:
        logger.scalar(rate_tag, rate, x)

    subs = result.subpolicies.get(seed)
    sub_info = None
    if subs is not None:
        subs.save(run_dir)
        returns = {}
        for i, name in enumerate(subs.names):
            act = greedy(subs.q[i])[None]
            own = policy_return(model, split.reward(model, name), act).item()
            returns[name] = {"own_reward": own, "full_reward": policy_return(model, full, act).item()}
            logger.scalar(f"train/sub/{name}/return", own, subs.steps)
            logger.scalar(f"train/sub/{name}/full_return", returns[name]["full_reward"], subs.steps)
        sub_info = {
            "source": source,
            "algo": subs.algo,
            "steps": subs.steps,
            "start": subs.start,
            "names": subs.names,
            "returns": returns,
        }
    if learning:
        save_composite(run_dir, learning, torch.stack([result.q[seed, m] for m in learning]))
    for mode in (m for m in modes if m in ZERO_SHOT_MODES):
        logger.scalar(f"eval/return/{mode}", result.curves[seed, mode][0], 0)

    soft_opt, _ = soft_value_iteration(model, full, algo.alpha, algo.gamma, tol=1e-9)
    v_star = soft_value(soft_opt, algo.alpha)
    metrics_modes = {}
    for mode in modes:
        entry = summarize(result.x, result.curves[seed, mode], optimal)
        if mode in ("value", "value_corrected"):
            phi = potential(
                mode, subs.q, algo.alpha, subs.zero_q, check_weights(cfg.shaping.get("weights"), len(subs.names))
            )
            # How far the potential is from the composite's own soft value: 0 would make learning trivial.
            entry["potential_gap"] = float(((phi - v_star).abs() * model.start).sum())
            logger.scalar(f"shaping/potential_gap/{mode}", entry["potential_gap"], 0)
        metrics_modes[mode] = entry
    metrics = {
        "algo": algo.name,
        "env": cfg.env.name,
        "seed": seed,
        "x_unit": algo.x_unit,
        "optimal_return": optimal,
        "budget": algo.composite_budget,
        "entropy_correction": bool(cfg.shaping.get("entropy_correction", False)),
        "subpolicies": sub_info,
        "elapsed_s": elapsed,
        "modes": metrics_modes,
    }
    curves = {mode: list(zip(result.x, result.curves[seed, mode])) for mode in modes}
    write_results(run_dir, metrics, curves, x_name=algo.x_unit[:-1])  # metrics.json last: the run is complete
    hp_metrics = {
        f"hparams/{m}/{k}": v for m, e in metrics_modes.items() for k, v in e.items() if isinstance(v, (int, float))
    }
    logger.hparams(cfg, hp_metrics)
    logger.close()
    return metrics


def summary_table(metrics: dict) -> str:
    """A short fixed-width table of ``metrics["modes"]`` for the terminal."""
    if metrics.get("status") == "preempted":
        kept = "its sub-policies are saved" if metrics.get("subpolicies_saved") else "nothing was saved yet"
        return (
            f"{metrics['algo']} on {metrics['env']} (seed {metrics['seed']}): stopped during the "
            f"{metrics['stage']} stage; {kept}"
        )
    unit = metrics.get("x_unit", "steps")
    lines = [
        f"{metrics['algo']} on {metrics['env']} (seed {metrics['seed']}), optimal return "
        f"{metrics['optimal_return']:.3f}; x = {unit}",
        f"{'mode':<16}{'to 99%':>10}{'to 95%':>10}{'AUC':>12}{'final':>12}",
    ]
    fmt = lambda v: "never" if v is None else str(v)  # noqa: E731
    for mode, e in metrics["modes"].items():
        lines.append(
            f"{mode:<16}{fmt(e['steps_to_99pct']):>10}{fmt(e['steps_to_95pct']):>10}"
            f"{e['auc']:>12.2f}{e['final_return']:>12.3f}"
        )  # a space before each, to -99999
    return "\n".join(lines)
