"""One mode's learners in two blend rounds, paired per seed (RESULTS.md, drum blending).

    python docs/results/drum/compare.py outputs/drum_blend5_sub outputs/drum_blend5_nopromp \
        --labels "with the ProMP term" "without"
    python docs/results/drum/compare.py outputs/drum_blend5_sub outputs/drum_blend5_fade --mode q_init \
        --labels q_init "q_init, faded"

Both folders are read by the report tool (``blend_rl.report``, the ``--mode`` learners of each, default ``none``:
validation F1 per evaluation, frames to each F1 level, final F1); printed per level: both learners' frames per seed,
the mean (censored at the budget, ``>=``) and the paired ratio of means B / A with its bootstrap CI and verdict
(``paired_ratio``: < 1 means round B's learner gets there in fewer frames); and the paired difference B - A of the
per-seed mean F1 over the online evaluations (an area under the F1 curve), of the F1 at each evaluation and of the
final F1, with paired percentile-bootstrap CIs over seeds (``bootstrap_ci``).
"""

import argparse

import numpy as np

from blend_rl.report import F1_LEVELS, aggregate, bootstrap_ci, collect_runs, paired_ratio

LEVELS = (0.5, 0.7, 0.8, *F1_LEVELS)


def mode_group(root: str, mode: str) -> dict:
    """``{seed: (budget, {level: frames or None}, F1 per evaluation)}`` of the folder's ``mode`` learners."""
    group = next((g for g in aggregate(collect_runs(root), root, f1_levels=LEVELS) if mode in g["modes"]), None)
    if group is None:
        raise SystemExit(f"{root} holds no finished {mode!r} learner (run the round's gather step first)")
    out = {}
    for i, row in enumerate(group["rows"]):
        if mode not in row["modes"]:
            continue
        reach = {level: group["drum"][f"frames_to_f1_{level:g}"][mode]["summary"]["values"][i] for level in LEVELS}
        out[row["seed"]] = (row["modes"][mode]["budget"], reach, group["f1_curves"][mode]["runs"][i])
    return out


def paired_difference(x: np.ndarray, y: np.ndarray) -> str:
    lo, hi = bootstrap_ci((y, x), lambda u, v, axis=-1: u.mean(axis) - v.mean(axis), paired=True)
    return f"{(y - x).mean():+.3f} [{lo:+.3f}, {hi:+.3f}]"


def main(root_a: str, root_b: str, mode: str, labels: tuple[str, str]) -> None:
    a, b = mode_group(root_a, mode), mode_group(root_b, mode)
    seeds = sorted(set(a) & set(b))
    la, lb = labels
    print(f"seeds {seeds}; {mode} learners; A = {la}: {root_a}; B = {lb}: {root_b}")
    for name, g in ((la, a), (lb, b)):
        f1 = np.array([g[s][2] for s in seeds])
        print(f"  {name}: F1 after pre-training {f1[:, 0].mean():.3f} ({', '.join(f'{x:.2f}' for x in f1[:, 0])}) | "
              f"final {f1[:, -1].mean():.3f} ({', '.join(f'{x:.2f}' for x in f1[:, -1])}) | mean over the "
              f"evaluations after 0 {f1[:, 1:].mean():.3f}")
    fa, fb = np.array([a[s][2] for s in seeds]), np.array([b[s][2] for s in seeds])
    for name, x, y in (("mean F1 over the online evaluations", fa[:, 1:].mean(1), fb[:, 1:].mean(1)),
                       ("final F1", fa[:, -1], fb[:, -1])):
        print(f"  {name}, B - A: {paired_difference(x, y)} (paired, over seeds)")
    print("  F1 at each evaluation, B - A: " + "; ".join(
        f"{i}: {paired_difference(fa[:, i], fb[:, i])}" for i in range(1, fa.shape[1])) + " (evaluation index)")
    for level in LEVELS:
        num, den = [b[s][1][level] for s in seeds], [a[s][1][level] for s in seeds]
        r = paired_ratio(num, den, [b[s][0] for s in seeds], [a[s][0] for s in seeds])
        shown = lambda v: ", ".join("never" if x is None else f"{x:,}" for x in v)  # noqa: E731
        print(f"  F1 {level:g}: A {shown(den)} | B {shown(num)} | ratio B/A {r['ratio']:.2f} "
              f"[{r['ci'][0]:.2f}, {r['ci'][1]:.2f}] ({r['kind']}), {r['verdict']}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("root_a")
    parser.add_argument("root_b")
    parser.add_argument("--mode", default="none", help="the learners to compare (default: none)")
    parser.add_argument("--labels", nargs=2, default=("A", "B"), help="names of the two rounds")
    args = parser.parse_args()
    main(args.root_a, args.root_b, args.mode, tuple(args.labels))
