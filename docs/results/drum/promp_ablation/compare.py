"""The ProMP term's effect on the `none` learner (RESULTS.md, drum blending), paired per seed.

    python docs/results/drum/promp_ablation/compare.py outputs/drum_blend5_sub outputs/drum_blend5_nopromp

Both folders are read by the report tool (``blend_rl.report``, its ``none`` group each: validation F1 per
evaluation, frames to each F1 level, final F1); printed per level: both learners' frames per seed, the mean
(censored at the budget, ``>=``) and the paired ratio of means without / with the ProMP term with its bootstrap CI
and verdict (``paired_ratio``: < 1 means the learner without the ProMP term gets there in fewer frames); and the
paired difference of the per-seed mean F1 over the online evaluations (an area under the F1 curve) and of the final
F1, with paired percentile-bootstrap CIs over seeds (``bootstrap_ci``).
"""

import sys

import numpy as np

from blend_rl.report import F1_LEVELS, aggregate, bootstrap_ci, collect_runs, paired_ratio

LEVELS = (0.5, 0.7, 0.8, *F1_LEVELS)


def none_group(root: str) -> dict:
    """``{seed: (budget, {level: frames or None}, F1 per evaluation)}`` of the folder's `none` learners."""
    group = next(g for g in aggregate(collect_runs(root), root, f1_levels=LEVELS) if "none" in g["modes"])
    out = {}
    for i, row in enumerate(group["rows"]):
        run = row["modes"]["none"]
        reach = {level: group["drum"][f"frames_to_f1_{level:g}"]["none"]["summary"]["values"][i] for level in LEVELS}
        out[row["seed"]] = (run["budget"], reach, group["f1_curves"]["none"]["runs"][i])
    return out


def main(with_promp: str, without: str) -> None:
    a, b = none_group(with_promp), none_group(without)
    seeds = sorted(set(a) & set(b))
    print(f"seeds {seeds}; with the ProMP term: {with_promp}; without: {without}")
    for name, g in (("with", a), ("without", b)):
        f1 = np.array([g[s][2] for s in seeds])
        print(f"  {name:8s} F1 after pre-training {f1[:, 0].mean():.3f} ({', '.join(f'{x:.2f}' for x in f1[:, 0])}) | "
              f"final {f1[:, -1].mean():.3f} ({', '.join(f'{x:.2f}' for x in f1[:, -1])}) | mean over the "
              f"evaluations after 0 {f1[:, 1:].mean():.3f}")
    fa, fb = np.array([a[s][2] for s in seeds]), np.array([b[s][2] for s in seeds])
    for name, x, y in (("mean F1 over the online evaluations", fa[:, 1:].mean(1), fb[:, 1:].mean(1)),
                       ("final F1", fa[:, -1], fb[:, -1])):
        lo, hi = bootstrap_ci((y, x), lambda u, v, axis=-1: u.mean(axis) - v.mean(axis), paired=True)
        print(f"  {name}, without - with: {(y - x).mean():+.3f} [{lo:+.3f}, {hi:+.3f}] (paired, over seeds)")
    for level in LEVELS:
        num, den = [b[s][1][level] for s in seeds], [a[s][1][level] for s in seeds]
        r = paired_ratio(num, den, [b[s][0] for s in seeds], [a[s][0] for s in seeds])
        shown = lambda v: ", ".join("never" if x is None else f"{x:,}" for x in v)  # noqa: E731
        print(f"  F1 {level:g}: with {shown(den)} | without {shown(num)} | ratio without/with {r['ratio']:.2f} "
              f"[{r['ci'][0]:.2f}, {r['ci'][1]:.2f}] ({r['kind']}), {r['verdict']}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
