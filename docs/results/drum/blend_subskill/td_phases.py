"""The critic's TD loss through the online phase, per learner and seed (RESULTS.md, drum blending: the faded warm
start).

    python docs/results/drum/blend_subskill/td_phases.py none=outputs/drum_blend5_sub/seed{s}/modes/none \
        q_init=outputs/drum_blend5_sub/seed{s}/modes/q_init "faded=outputs/drum_blend5_fade/seed{s}/modes/q_init"

Each argument is ``label=folder pattern`` (``{s}`` is the seed). Reads TensorBoard's ``train/loss_qvalue`` of each
run folder and prints its mean over 4 k-frame phases of the online phase (``--phase``), per seed and as the mean over
the seeds every learner has. In these paired runs the learners share their pre-training and random numbers, so a
loss that grows says the critic's target drifts away from what its network fits.
"""

import argparse
from pathlib import Path

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator


def td_loss(folder: Path) -> list[tuple[int, float]] | None:
    if not folder.is_dir():
        return None
    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    acc.Reload()
    if "train/loss_qvalue" not in acc.Tags()["scalars"]:
        return None
    return [(e.step, e.value) for e in acc.Scalars("train/loss_qvalue")]


def main(specs: list[str], seeds: list[int], phase: int, frames: int) -> None:
    learners = [spec.split("=", 1) for spec in specs]
    edges = list(range(0, frames + 1, phase))
    head = " ".join(f"{f'{lo // 1000}-{hi // 1000} k':>9}" for lo, hi in zip(edges, edges[1:]))
    print(f"train/loss_qvalue, mean per phase of the online frames; seeds {seeds}\n{'seed':>4} {'learner':<10} {head}")
    table = {}
    for s in seeds:
        for label, pattern in learners:
            points = td_loss(Path(pattern.format(s=s)))
            if points is None:
                continue
            row = [float(np.mean([v for step, v in points if lo < step <= hi] or [np.nan]))
                   for lo, hi in zip(edges, edges[1:])]
            table[(s, label)] = row
            print(f"{s:>4} {label:<10} " + " ".join(f"{v:>9.2f}" for v in row))
    common = [s for s in seeds if all((s, label) in table for label, _ in learners)]
    for label, _ in learners:
        if common:
            mean = np.mean([table[(s, label)] for s in common], axis=0)
            print(f"{'mean':>4} {label:<10} " + " ".join(f"{v:>9.2f}" for v in mean) + f"  (seeds {common})")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("learners", nargs="+", help="label=folder pattern with {s} for the seed")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--phase", type=int, default=4000, help="frames per phase")
    parser.add_argument("--frames", type=int, default=20000, help="online frames of the runs")
    args = parser.parse_args()
    main(args.learners, args.seeds, args.phase, args.frames)
