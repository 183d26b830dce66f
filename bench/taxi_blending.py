"""Sample-complexity benchmark of Taxi blending: every mode against `none`, over many seeds, with CIs.

    python bench/taxi_blending.py [--seeds 10] [--quick]

Runs exactly what ``python train.py experiment=taxi_blend seed=k`` (deterministic) and
``experiment=taxi_blend_noisy`` (10 % noise) run, for seeds 0..N-1, batched into one vectorised job per env (a
seed's result does not depend on its batch-mates, so these are the single runs' numbers). Soft value iteration is
exact and seed-independent: it is reported once per env.

For each mode it prints steps to 99 % (deterministic) / 95 % (noisy) of the optimal return: seeds that reached it,
mean, IQM, and the paired ratio mode/none with a 95 % bootstrap CI. Never reaching the threshold is censored at
the budget, so a ratio against a censored `none` is an upper bound ("<="). The last lines are the claims of the
Taxi issue, each with the measured figure.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from blend_rl.curves import steps_to, threshold  # noqa: E402
from blend_rl.envs.taxi import SubRewards  # noqa: E402
from blend_rl.experiments.taxi_blend import blend, make_model, write_run  # noqa: E402
from blend_rl.report import iqm, paired_ratio  # noqa: E402
from blend_rl.schema import register_configs  # noqa: E402
from blend_rl.shaping.potentials import MODES  # noqa: E402
from blend_rl.tabular.algos import make_tabular_algo  # noqa: E402
from blend_rl.tabular.evaluation import optimal_return  # noqa: E402

BLENDING = ("value", "value_corrected", "log_policy")


def config(overrides):
    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


def exact_subpolicies(cfg):
    """Sub-policies solved exactly by soft value iteration, to separate sub-policy quality from the blending."""
    vi = config(["env=" + cfg.env.name, "algo=soft_vi", "progress=false"])
    model = make_model(vi.env)
    split = SubRewards(OmegaConf.to_container(vi.env.subrewards), model)
    res = blend(vi, model, split, make_tabular_algo(vi.algo, model), [0], ["value"])
    return res.subpolicies[0]


def measure(cfg, seeds, fraction, loaded=None, out: Path | None = None):
    """Steps to the threshold per mode and seed; with ``out``, also one run folder per seed for the report."""
    model = make_model(cfg.env)
    split = SubRewards(OmegaConf.to_container(cfg.env.subrewards), model)
    algo = make_tabular_algo(cfg.algo, model)
    t0 = time.perf_counter()
    res = blend(cfg, model, split, algo, seeds, list(MODES), loaded=loaded)
    elapsed = time.perf_counter() - t0
    if out is not None:
        for seed in seeds:
            run_dir = out / f"{algo.name}_{cfg.env.name}" / f"seed{seed}"
            (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
            seed_cfg = cfg.copy()
            seed_cfg.seed = seed
            OmegaConf.save(seed_cfg, run_dir / ".hydra" / "config.yaml")
            write_run(run_dir, seed_cfg, model, split, algo, res, seed, list(MODES), "trained", elapsed)
    target = threshold(optimal_return(model, model.reward()), fraction)
    steps = {m: [steps_to(res.x, res.curves[s, m], target) for s in seeds] for m in MODES}
    # A second, threshold-free yardstick: steps until a mode first matches what `none` reached at the end of its
    # budget (the same seed's final return). It separates modes where no one reaches the optimum-based threshold.
    match = {m: [steps_to(res.x, res.curves[s, m], res.curves[s, "none"][-1]) for s in seeds] for m in MODES}
    measure.last_match = match
    return steps, algo.composite_budget, algo.subpolicy_budget, elapsed


def fmt(v):
    return "never" if v is None else f"{v:.0f}"


def table(title, steps, budget, fraction, unit, what=None):
    what = what or f"{fraction:.0%} of the optimal return"
    print(f"\n## {title}: {unit} to {what} (budget {budget})")
    print(f"{'mode':<16}{'reached':>8}{'mean':>11}{'IQM':>11}{'ratio/none':>12}  95% CI          verdict")
    ratios = {}
    for mode in MODES:
        v = steps[mode]
        cens = np.array([budget if x is None else x for x in v], dtype=float)
        reached = sum(x is not None for x in v)
        line = f"{mode:<16}{reached:>5}/{len(v):<2}{cens.mean():>11.0f}{iqm(cens):>11.0f}"
        if mode != "none":
            r = paired_ratio(v, steps["none"], [budget] * len(v), [budget] * len(v))
            ratios[mode] = r
            mark = {"exact": "", "lower": ">=", "upper": "<=", "unknown": "?"}[r["kind"]]
            line += f"{mark + format(r['ratio'], '.2f'):>12}  [{r['ci'][0]:.2f}, {r['ci'][1]:.2f}]   {r['verdict']}"
        print(line)
    return ratios


def best(ratios):
    cands = {m: r for m, r in ratios.items() if m in BLENDING}
    return min(cands.items(), key=lambda kv: kv[1]["ratio"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="small budgets, to check the script runs")
    ap.add_argument("--out", type=Path, default=None,
                    help="also write one run folder per seed here (then: python -m blend_rl.report OUT)")
    args = ap.parse_args(argv)
    seeds = list(range(args.seeds))
    quick = ["algo.steps=20000", "algo.subpolicy_steps=50000"] if args.quick else []
    claims = []
    for name, exp, fraction, target_ratio in (("deterministic Taxi", "taxi_blend", 0.99, 1 / 2),
                                              ("Taxi, 10 % noise", "taxi_blend_noisy", 0.95, 1 / 3)):
        cfg = config([f"experiment={exp}", "progress=false"] + quick)
        steps, budget, sub_budget, el = measure(cfg, seeds, fraction, out=args.out)
        ratios = table(f"tabular soft Q-learning, {name} ({len(seeds)} seeds, sub-policies {sub_budget} steps "
                       f"each, not counted; {el:.0f} s)", steps, budget, fraction, "env steps")
        match = table(f"same runs, {name}", measure.last_match, budget, fraction, "env steps",
                      what="the final return of `none` (same seed)")
        m_mode, m_r = best(match)
        claims.append(f"{name}: to match none's final return, best blending mode {m_mode} needs {m_r['ratio']:.2f}x "
                      f"the steps (CI [{m_r['ci'][0]:.2f}, {m_r['ci'][1]:.2f}], {m_r['kind']}, {m_r['verdict']})")
        mode, r = best(ratios)
        ok = r["ratio"] <= target_ratio and r["excludes_one"] and r["kind"] in ("exact", "upper")
        claims.append(f"{name}: best blending mode {mode} needs {r['ratio']:.2f}x the steps of none "
                      f"(CI [{r['ci'][0]:.2f}, {r['ci'][1]:.2f}], {r['kind']}); claim <= {target_ratio:.2f} with CI "
                      f"excluding 1: {'MET' if ok else 'NOT MET'}")
        # The same composite learners on *exact* sub-policies: how much of the result is sub-policy quality?
        steps_x, _, _, el = measure(cfg, seeds, fraction, loaded=exact_subpolicies(cfg))
        ratios_x = table(f"same, sub-policies exact (soft VI) instead of learned ({el:.0f} s)", steps_x, budget,
                         fraction, "env steps")
        mode, r = best(ratios_x)
        claims.append(f"{name}, exact sub-policies: best blending mode {mode} needs {r['ratio']:.2f}x the steps of "
                      f"none (CI [{r['ci'][0]:.2f}, {r['ci'][1]:.2f}], {r['kind']})")
        vi = config([f"experiment={exp}", "algo=soft_vi", "progress=false"] if exp == "taxi_blend" else
                    ["env=taxi_noisy", "algo=soft_vi", "progress=false"])
        vsteps, vbudget, _, _ = measure(vi, [0], 0.99, out=args.out)
        table(f"soft value iteration, {name} (exact, seed-independent)", vsteps, vbudget, 0.99, "iterations")
        vbest = min((vsteps[m][0] if vsteps[m][0] is not None else 10**9, m) for m in BLENDING)
        claims.append(f"{name}: soft VI best blending mode {vbest[1]} reaches 99 % in "
                      f"{fmt(vsteps[vbest[1]][0])} iterations (none: {fmt(vsteps['none'][0])}); claim <= 5: "
                      f"{'MET' if vbest[0] <= 5 else 'NOT MET'}")
    print("\n## Claims")
    for c in claims:
        print("- " + c)


if __name__ == "__main__":
    main()
