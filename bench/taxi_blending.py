"""Sample-complexity benchmark of Taxi composition: every mode (old and new) against `none`, 10 seeds, with CIs.

    python bench/taxi_blending.py [--seeds 10] [--quick] [--envs taxi,taxi_noisy] [--json OUT.json] [--out DIR]

Per env (deterministic Taxi: 150 k composite steps, 99 % threshold; 10 % noise: 2 M steps, 95 %) and per source of
sub-policies (``exact``: soft VI; ``learned``: tabular soft Q from Taxi's starts; ``uniform``: tabular soft Q from
uniform starts, ``algo.subpolicy_start=uniform``), one table of every mode for tabular soft Q-learning, and one for
soft value iteration (exact, seed-independent). It runs what ``python train.py experiment=taxi_blend seed=k
[overrides]`` runs, batched (a seed's result does not depend on its batch-mates). The rows:

* ``none``, ``value``, ``value_corrected``, ``log_policy``, ``q_init``, ``q_sum``, ``max_q`` (the old "gpi": max over
  own values), ``gpi`` (true GPI), as in ``shaping=all``;
* ``q_init+ec`` / ``q_sum+ec``: ``shaping.entropy_correction=true``;
* ``value[0,1]``: ``shaping.weights=[0,1]`` (the task sub-policy's value alone); ``value_corrected~fade``:
  ``shaping.scale_fade=[B/3, 2B/3]`` of the budget B (ends on the unshaped task).

Steps to the threshold: seeds that reached it, mean (censored at the budget), IQM, the paired ratio mode / none with
a 95 % bootstrap CI (``<=`` / ``>=``: a bound, from censoring). Zero-shot rows also give their return as a fraction
of the optimum. Sub-policy steps are never counted in a composite's steps (they are printed in the title).
The last lines check the issue's targets. ``--dropoff-nonterminal`` adds the soft VI table on a variant where the
drop-off does not end the episode (it leads to an absorbing zero-reward state instead). ``--value-errors`` only
compares the learned sub-policies' soft values (Taxi starts and uniform starts) with the exact ones; ``--gpi-errors``
only compares zero-shot ``gpi`` on the learned evaluation tables with ``gpi`` on the exact evaluation of the same
learned sub-policies (which part of its gap to the optimum is the tables', which the sub-policies').

``--out DIR`` also writes one run folder per (setting, source, pass, seed), as ``train.py`` writes it (ARCHITECTURE.md,
"metrics.json"), for ``python -m blend_rl.report DIR``: ``DIR/tabular_soft_q_<env>/<source>/<pass>/seed<k>`` and
``DIR/soft_vi_<env>/<pass>/seed0``, ``<pass>`` ``all`` or a variant's option. The report labels the rows as the
tables here do (``blend_rl.shaping.modes.variant_label``) and keeps each sub-policy source a group of its own. Each
pass's folders are written when it ends, and a progress line per pass goes to stderr (time, CPU minutes).
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from blend_rl.curves import steps_to, threshold  # noqa: E402
from blend_rl.envs.taxi import SubRewards  # noqa: E402
from blend_rl.experiments.taxi_blend import blend, make_model, write_run  # noqa: E402
from blend_rl.report import iqm, paired_ratio  # noqa: E402
from blend_rl.schema import register_configs  # noqa: E402
from blend_rl.shaping.modes import REGISTRY, base_mode, variant_label  # noqa: E402
from blend_rl.shaping.potentials import MODES, gpi_table, soft_value  # noqa: E402
from blend_rl.tabular.algos import make_tabular_algo, uniform_start  # noqa: E402
from blend_rl.tabular.evaluation import greedy, optimal_return, policy_return  # noqa: E402
from blend_rl.tabular.policy_eval import evaluate_subpolicies, task_values  # noqa: E402

EXACT_SOURCE = "exact (soft value iteration, in the bench; counted in iterations)"
DROPOFF_ENV = "taxi_dropoff_nonterminal"  # the bench-only env variant's name in its run folders
POTENTIAL_ROWS = ("value", "value_corrected", "value[0,1]", "value_corrected~fade")  # keep the optimum
ENVS = {"taxi": ("taxi_blend", 0.99), "taxi_noisy": ("taxi_blend_noisy", 0.95)}  # env: (experiment, threshold)
SOURCES = ("exact", "learned", "uniform")  # where the sub-policies come from (the module docstring)


def variants(budget):
    """(name, overrides, modes) run beside ``shaping=all``; a row's label is ``variant_label(mode, its shaping)``."""
    third = budget // 3
    return (
        ("entropy_correction", ["shaping.entropy_correction=true"], ["q_init", "q_sum"]),
        ("weights", ["shaping.weights=[0,1]"], ["value"]),
        ("scale_fade", [f"shaping.scale_fade=[{third},{2 * third}]"], ["value_corrected"]),
    )


def config(overrides):
    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


def write_runs(out, cfg, model, split, algo, res, seeds, modes, source, elapsed, env_name=None):
    """One run folder per seed, ``out/seed<k>``, as ``train.py`` writes it (``.hydra/config.yaml``, ``metrics.json``,
    ``curves.csv``, the tables), for ``python -m blend_rl.report``. ``env_name``: the name a bench-only variant of the
    env gets in them (the report groups by it)."""
    for seed in seeds:
        run_dir = Path(out) / f"seed{seed}"
        (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
        seed_cfg = copy.deepcopy(cfg)
        seed_cfg.seed = seed
        seed_cfg.shaping.modes = list(modes)
        if env_name is not None:
            seed_cfg.env.name = env_name
        OmegaConf.save(seed_cfg, run_dir / ".hydra" / "config.yaml")
        write_run(run_dir, seed_cfg, model, split, algo, res, seed, list(modes), source, elapsed)


def run_setting(base, seeds, loaded=None, model_fn=None, zero_shot_only=False, out=None, source=None, env_name=None):
    """Every row for one (env, algo, sub-policy source); returns (x, curves {label: [per seed]}, model, subs).

    ``zero_shot_only``: only the zero-shot rows (no composite learning: cheap where learning is not). ``out``: also
    write each pass's run folders, ``out/all/seed<k>`` (``shaping=all``) and ``out/<variant>/seed<k>``, as soon as
    the pass ends (``source``: the sub-policies' ``source`` in them; ``env_name``: see :func:`write_runs`)."""
    cfg = config(base)
    model = make_model(cfg.env) if model_fn is None else model_fn(make_model(cfg.env))
    split = SubRewards(OmegaConf.to_container(cfg.env.subrewards), model)
    algo = make_tabular_algo(cfg.algo, model)
    main_modes = [m for m in MODES if not zero_shot_only or REGISTRY[m].kind == "zero_shot"]
    t0 = time.perf_counter()
    res = blend(cfg, model, split, algo, seeds, main_modes, loaded=loaded)
    el = time.perf_counter() - t0
    progress(f"pass shaping=all ({len(main_modes)} modes, {len(seeds)} seeds): {el:.0f} s")
    if out is not None:
        write_runs(Path(out) / "all", cfg, model, split, algo, res, seeds, main_modes, source, el, env_name)
    curves = {variant_label(m, cfg.shaping): [res.curves[s, m] for s in seeds] for m in main_modes}
    subs = res.subpolicies
    for name, extra, modes in variants(algo.composite_budget):
        if zero_shot_only:
            modes = [m for m in modes if REGISTRY[m].kind == "zero_shot"]
            if not modes:
                continue
        vcfg = config(base + extra)
        valgo = make_tabular_algo(vcfg.algo, model)
        t0 = time.perf_counter()
        vres = blend(vcfg, model, split, valgo, seeds, modes, loaded=subs)
        el = time.perf_counter() - t0
        progress(f"pass {' '.join(extra)} ({', '.join(modes)}): {el:.0f} s")
        if out is not None:
            write_runs(Path(out) / name, vcfg, model, split, valgo, vres, seeds, modes, source, el, env_name)
        for m in modes:
            curves[variant_label(m, vcfg.shaping)] = [vres.curves[s, m] for s in seeds]
    return res.x, curves, model, algo, subs


def progress(line):
    """One timestamped progress line on stderr (a long run shows which passes are done)."""
    print(f"[{time.strftime('%H:%M:%S')}, {time.process_time() / 60:.1f} CPU-min] {line}", file=sys.stderr, flush=True)


def exact_subpolicies(env, model_fn=None):
    """Sub-policies solved exactly by soft value iteration (with their exact per-sub-reward evaluations)."""
    cfg = config([f"env={env}", "algo=soft_vi", "progress=false", "shaping.modes=[gpi]"])
    model = make_model(cfg.env) if model_fn is None else model_fn(make_model(cfg.env))
    split = SubRewards(OmegaConf.to_container(cfg.env.subrewards), model)
    return blend(cfg, model, split, make_tabular_algo(cfg.algo, model), [0], ["gpi"]).subpolicies[0]


def nonterminal_dropoff(model):
    """The drop-off no longer ends the episode: it enters an absorbing state with zero reward on every action.

    Absorbing states are those no episode can be in (not reachable from a start without a terminating step: the
    passenger-at-destination states); the optimal policy and every return are those of the episodic task.
    """
    absorbing = uniform_start(model) == 0
    nxt, term = model.next_state.clone(), model.terminated.clone()
    terms = {k: v.clone() for k, v in model.terms.items()}
    idx = torch.arange(model.n_states)[:, None, None].expand_as(nxt)
    nxt[absorbing] = idx[absorbing]
    for v in terms.values():
        v[absorbing] = 0.0
    term[:] = False
    return replace(model, next_state=nxt, terminated=term, terms=terms)


def value_errors(seeds):
    """Learned sub-policy values against the exact ones (deterministic Taxi), from Taxi's and from uniform starts.

    Per seed and sub-policy: the mean soft value over Taxi's start states, learned and exact, and the mean absolute
    error over every non-terminal state. Returns {start: {seed: {name: (learned, exact, err)}}}."""
    exact = exact_subpolicies("taxi")
    out = {}
    for start in ("env", "uniform"):
        cfg = config(
            [
                "experiment=taxi_blend",
                "progress=false",
                "algo.steps=1000",
                f"algo.subpolicy_start={start}",
                "shaping.modes=[value]",
            ]
        )
        model = make_model(cfg.env)
        split = SubRewards(OmegaConf.to_container(cfg.env.subrewards), model)
        subs = blend(cfg, model, split, make_tabular_algo(cfg.algo, model), seeds, ["value"]).subpolicies
        live, st = uniform_start(model) > 0, model.start > 0
        out[start] = {}
        for seed in seeds:
            row = {}
            for i, name in enumerate([*split.names, "zero"]):
                learned = subs[seed].q[i] if i < len(split.names) else subs[seed].zero_q
                ex = exact.q[i] if i < len(split.names) else exact.zero_q
                vl, ve = soft_value(learned, exact.alpha), soft_value(ex, exact.alpha)
                row[name] = (float(vl[st].mean()), float(ve[st].mean()), float((vl[live] - ve[live]).abs().mean()))
            out[start][seed] = row
            print(
                f"value errors, sub-policies from {start} starts, seed {seed}: "
                + "; ".join(
                    f"V_{n} at the starts {a:.1f} (exact {b:.1f}), mean |error| over non-terminal states {c:.1f}"
                    for n, (a, b, c) in row.items()
                )
            )
    return out


def greedy_occupancy(model, actions):
    """``(S,)`` bool: the states a deterministic policy ``actions`` (``(S,)``) reaches from Taxi's starts within the
    time limit (forward propagation of the start distribution; terminating outcomes leave it)."""
    s_idx = torch.arange(model.n_states)
    p = model.prob[s_idx, actions] * (~model.terminated[s_idx, actions]).to(model.prob.dtype)  # (S, K)
    ns = model.next_state[s_idx, actions]  # (S, K)
    d, seen = model.start.clone(), model.start > 0
    for _ in range(model.time_limit - 1):
        d = torch.zeros_like(d).index_add_(0, ns.reshape(-1), (d[:, None] * p).reshape(-1))
        seen |= d > 1e-12
    return seen


def gpi_errors_of(model, split, subs):
    """Why zero-shot ``gpi`` over learned sub-policies fails or not: their learned evaluation tables against the exact
    evaluation of the same (learned) sub-policies.

    Returns a dict: ``learned`` / ``exact_eval``: the greedy return of GPI on the learned tables / on the exact
    evaluation of the same Boltzmann sub-policies (the difference is the tables' fault; what is left below the
    optimum is the sub-policies'); ``v_err_live``: mean |learned - exact| of the GPI state value
    ``max_a max_i Q^{pi_i}_r(s, a)`` over every non-terminal state; over the ``path_states`` states learned GPI's
    greedy policy visits from Taxi's starts: ``wrong_path``, how many of its actions are worse than the best under
    the exact evaluation (ties, which are many on Taxi, are not wrong), and ``over_path``, the largest overestimate
    ``learned - exact`` of the value of the action it picks (what makes a max pick a wrong action), and
    ``untouched_wrong``, how many of the wrong picks come from a table entry the learner never updated (every
    component still at its initial 0, above the true value of an action that is wrong)."""
    split_w = torch.tensor(split.weight_matrix(model.term_names), dtype=torch.float64)
    exact = evaluate_subpolicies(model, subs.q, split_w, subs.alpha, subs.gamma)
    g_learned, g_exact = gpi_table(subs.evals), gpi_table(exact)
    a_learned, a_exact = greedy(g_learned), greedy(g_exact)
    full = model.reward()
    path, live = greedy_occupancy(model, a_learned), uniform_start(model) > 0
    s_idx = torch.arange(model.n_states)
    best = g_exact.max(-1).values
    v_err = (g_learned.max(-1).values - best).abs()
    picked = g_exact[s_idx, a_learned]
    wrong = picked < best - 1e-6 * g_exact.abs().max()
    over = g_learned[s_idx, a_learned] - picked
    chooser = task_values(subs.evals)[:, s_idx, a_learned].argmax(0)  # the sub-policy whose value GPI picked
    untouched = (subs.evals[chooser, :, s_idx, a_learned] == 0).all(-1)
    return {
        "learned": policy_return(model, full, a_learned[None]).item(),
        "exact_eval": policy_return(model, full, a_exact[None]).item(),
        "v_err_live": float(v_err[live].mean()),
        "wrong_path": int((wrong & path).sum()),
        "over_path": float(over[path].max()),
        "untouched_wrong": int((untouched & wrong & path).sum()),
        "path_states": int(path.sum()),
    }


def gpi_errors(seeds, envs=tuple(ENVS)):
    """:func:`gpi_errors_of` per env, sub-policy start (Taxi's, uniform) and seed, each sub-policy trained as the
    Taxi experiments train it (tabular soft Q, its own budget); returns {env: {start: {seed: dict}}}."""
    out = {}
    for env in envs:
        out[env] = {}
        for start in ("env", "uniform"):
            cfg = config(
                [f"experiment={ENVS[env][0]}", "progress=false", f"algo.subpolicy_start={start}", "shaping.modes=[gpi]"]
            )
            model = make_model(cfg.env)
            split = SubRewards(OmegaConf.to_container(cfg.env.subrewards), model)
            subs = blend(cfg, model, split, make_tabular_algo(cfg.algo, model), seeds, ["gpi"]).subpolicies
            opt = optimal_return(model, model.reward())
            out[env][start] = {}
            for seed in seeds:
                row = out[env][start][seed] = gpi_errors_of(model, split, subs[seed])
                print(
                    f"gpi errors, {env}, sub-policies from {start} starts, seed {seed}: greedy return on the learned "
                    f"tables {row['learned']:.2f}, on the exact evaluation of the same sub-policies "
                    f"{row['exact_eval']:.2f} (optimal {opt:.2f}); mean |error| of the GPI state value "
                    f"{row['v_err_live']:.1f} over non-terminal states; of the {row['path_states']} states learned "
                    f"GPI visits, {row['wrong_path']} where its action is wrong under the exact evaluation, the "
                    f"largest overestimate of its action's value {row['over_path']:.1f}; "
                    f"{row['untouched_wrong']} of the wrong picks from a table entry never updated (still 0)",
                    flush=True,
                )
    return out


def fmt(v):
    return "never" if v is None else f"{v:.0f}"


def table(title, x, curves, model, budget, fraction, unit, seeds):
    """Print one table; returns {label: {steps, ratio, frac}}."""
    opt = optimal_return(model, model.reward())
    target = threshold(opt, fraction)
    print(
        f"\n## {title}\n{unit} to {fraction:.0%} of the optimal return {opt:.3f} (budget {budget}); "
        f"zero-shot: greedy return / |optimal|"
    )
    print(
        f"{'mode':<22}{'reached':>8}{'mean':>10}{'IQM':>10}{'ratio/none':>12}  {'95% CI':<16}{'verdict':<26}"
        f"{'final ret':>10}"
    )
    steps = {m: [steps_to(x, c, target) for c in cs] for m, cs in curves.items()}
    out = {}
    for label, cs in curves.items():
        v = steps[label]
        cens = np.array([budget if s is None else s for s in v], dtype=float)
        reached = sum(s is not None for s in v)
        final = float(np.mean([c[-1] for c in cs]))
        zero = REGISTRY[base_mode(label)].kind == "zero_shot"
        entry = {"steps": v, "final_return": [float(c[-1]) for c in cs], "zero_shot": zero}
        line = f"{label:<22}{reached:>5}/{len(v):<2}{cens.mean():>10.0f}{iqm(cens):>10.0f}"
        if label != "none" and "none" in steps:
            r = paired_ratio(v, steps["none"], [budget] * len(v), [budget] * len(v))
            entry["ratio"] = {k: r[k] for k in ("ratio", "ci", "kind", "verdict")}
            mark = {"exact": "", "lower": ">=", "upper": "<=", "unknown": "?"}[r["kind"]]
            line += (
                f"{mark + format(r['ratio'], '.2f'):>12}  [{r['ci'][0]:.2f}, {r['ci'][1]:.2f}]"
                f"{'':<4}{r['verdict'][:25]:<26}"
            )
        else:
            line += f"{'':>12}  {'':<16}{'':<26}"
        line += f"{final:>10.2f}"
        if zero:
            fr = [float(c[-1]) / abs(opt) for c in cs]
            entry["frac_of_optimal"] = fr
            entry["reaches_threshold"] = [bool(c[-1] >= target - 1e-9) for c in cs]
            line += f"  ({np.mean(fr):+.3f} x |opt|, {sum(entry['reaches_threshold'])}/{len(cs)} at the threshold)"
        print(line)
        out[label] = entry
    out["_optimal"] = opt
    out["_target"] = target
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="small budgets, to check the script runs")
    ap.add_argument("--envs", default=",".join(ENVS))
    ap.add_argument("--sources", default=",".join(SOURCES))
    ap.add_argument("--dropoff-nonterminal", action="store_true")
    ap.add_argument(
        "--zero-shot-only",
        default="",
        help="comma list of envs whose tabular soft Q tables hold only the zero-shot rows (no learning)",
    )
    ap.add_argument("--json", type=Path, default=None, help="also write every figure here")
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="also write run folders for `python -m blend_rl.report OUT`: OUT/<algo>_<env>[/<source>]/<pass>/seed<k>",
    )
    ap.add_argument(
        "--value-errors",
        action="store_true",
        help="only compare the learned sub-policies' values with the exact ones (deterministic Taxi)",
    )
    ap.add_argument(
        "--gpi-errors",
        action="store_true",
        help="only compare zero-shot gpi on the learned evaluation tables with gpi on the exact evaluation of the "
        "same learned sub-policies (the envs of --envs, both start distributions)",
    )
    args = ap.parse_args(argv)
    for flag, given, known in (
        ("--envs", args.envs, tuple(ENVS)),
        ("--sources", args.sources, SOURCES),
    ):
        bad = [v for v in given.split(",") if v not in known]
        if bad:
            ap.error(f"{flag}: unknown {', '.join(bad)}; choose from {','.join(known)}")
    seeds = list(range(args.seeds))
    if args.gpi_errors or args.value_errors:  # a diagnostic only, no tables
        out = gpi_errors(seeds, args.envs.split(",")) if args.gpi_errors else value_errors(seeds)
        if args.json is not None:
            args.json.write_text(json.dumps(out, indent=1) + "\n")
        return
    print("command: python bench/taxi_blending.py " + " ".join(argv if argv is not None else sys.argv[1:]))
    results, claims = {}, []
    for env in args.envs.split(","):
        exp, fraction = ENVS[env]
        quick = ["algo.steps=20000", "algo.subpolicy_steps=50000"] if args.quick else []
        for source in args.sources.split(","):
            base = [f"experiment={exp}", "progress=false"] + quick
            loaded = None
            if source == "exact":
                loaded = exact_subpolicies(env)
            elif source == "uniform":
                base = base + ["algo.subpolicy_start=uniform"]
            t0 = time.perf_counter()
            progress(f"tabular soft Q, {env}, {source} sub-policies")
            x, curves, model, algo, subs = run_setting(
                base,
                seeds,
                loaded,
                zero_shot_only=env in args.zero_shot_only.split(","),
                out=None if args.out is None else args.out / f"tabular_soft_q_{env}" / source,
                source=EXACT_SOURCE if source == "exact" else "trained",
            )
            el = time.perf_counter() - t0
            starts = "uniform" if source == "uniform" else "Taxi"
            sub_txt = (
                "exact (soft VI)"
                if source == "exact"
                else f"learned, {algo.subpolicy_budget} steps each from {starts} starts, not counted"
            )
            key = f"tabular_soft_q/{env}/{source}"
            results[key] = table(
                f"tabular soft Q-learning, {env}, sub-policies {sub_txt} ({len(seeds)} seeds, {el:.0f} s)",
                x,
                curves,
                model,
                algo.composite_budget,
                fraction,
                "env steps",
                seeds,
            )
            sys.stdout.flush()
        vi_base = [f"env={env}", "algo=soft_vi", "shaping=all", "progress=false"]
        progress(f"soft value iteration, {env}")
        x, curves, model, algo, _ = run_setting(
            vi_base, [0], out=None if args.out is None else args.out / f"soft_vi_{env}", source="trained"
        )
        results[f"soft_vi/{env}"] = table(
            f"soft value iteration, {env} (exact, seed-independent)",
            x,
            curves,
            model,
            algo.composite_budget,
            0.99,
            "iterations",
            [0],
        )
        if args.dropoff_nonterminal and env == "taxi":
            x, curves, model, algo, _ = run_setting(
                vi_base,
                [0],
                loaded=exact_subpolicies(env, nonterminal_dropoff),
                model_fn=nonterminal_dropoff,
                out=None if args.out is None else args.out / f"soft_vi_{DROPOFF_ENV}",
                source=EXACT_SOURCE,
                env_name=DROPOFF_ENV,
            )
            results[f"soft_vi/{env}/dropoff_nonterminal"] = table(
                f"soft value iteration, {env} with a non-terminal drop-off (absorbing zero-reward state)",
                x,
                curves,
                model,
                algo.composite_budget,
                0.99,
                "iterations",
                [0],
            )
        sys.stdout.flush()

    print("\n## Targets")
    for env, (_, need) in ENVS.items():
        r = results.get(f"tabular_soft_q/{env}/exact")
        if r is None:
            continue
        for mode in ("gpi", "q_sum+ec") if env == "taxi" else ("gpi",):
            fr = r[mode]["reaches_threshold"]
            claims.append(
                f"zero-shot {mode}, exact sub-policies, {env}: return {r[mode]['final_return'][0]:.3f} "
                f"(optimal {r['_optimal']:.3f}); >= {need:.0%} of optimal: "
                f"{'MET' if all(fr) else 'NOT MET'}"
            )
    for source in ("uniform", "learned"):
        r = results.get(f"tabular_soft_q/taxi/{source}")
        if r is None:
            continue
        cands = {m: r[m]["ratio"] for m in POTENTIAL_ROWS if m in r}
        m, rr = min(cands.items(), key=lambda kv: kv[1]["ratio"])
        ok = rr["ratio"] <= 0.5 and rr["ci"][1] < 1 and rr["kind"] in ("exact", "upper")
        claims.append(
            f"tabular soft Q, {source} sub-policies, deterministic Taxi: best potential-based mode {m} needs "
            f"{rr['ratio']:.2f}x the steps of none to 99 % (CI [{rr['ci'][0]:.2f}, {rr['ci'][1]:.2f}], "
            f"{rr['kind']}); target <= 0.5 with CI below 1: {'MET' if ok else 'NOT MET'}"
        )
    for c in claims:
        print("- " + c)
    if args.json is not None:

        def clean(o):
            if isinstance(o, dict):
                return {k: clean(v) for k, v in o.items()}
            if isinstance(o, (list, tuple)):
                return [clean(v) for v in o]
            if isinstance(o, (np.floating, np.integer)):
                return o.item()
            return o

        args.json.write_text(json.dumps(clean({"results": results, "claims": claims}), indent=1) + "\n")


if __name__ == "__main__":
    main()
