"""How hard each learner's critic target is to fit, and what its reward does (RESULTS.md, drum blending).

    python docs/results/drum/blend_subskill/critic_loss.py outputs/drum_blend5_sub [outputs/drum_blend_oracle]

For every learning mode of the blend folder (``seed<s>/modes/<mode>``; the oracle folder's ``seed<s>`` as
``oracle``) reads TensorBoard's ``pretrain/loss_qvalue`` (its last value, after the demonstration pre-training) and
``train/loss_qvalue`` (mean over the online phase) and prints them per seed and on the mean over seeds. Shaping
changes the critic's regression target (``Q - Phi`` instead of ``Q``) and nothing else in these paired runs, so a
higher loss says the shaped target is the harder one for the same network and data.

Second table, for the shaped modes: the mean per-step reward the learner trains on (``shaping/reward_mean``, on its
replay batches) and the raw reward of the same batches (``shaping/reward_raw_mean``), at the first and the last
logged point of the online phase, mean over seeds: a learner whose own reward rises while the raw reward falls is
maximising something other than the task.
"""

import sys
from pathlib import Path

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from blend_rl.report import BLEND_MODES

MODES = ("none", *BLEND_MODES, "q_init")  # q_init: a warm start, not a blend (its critic learns Q - sum_i Q_i)


def scalars(folder: Path) -> dict[str, list[float]]:
    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    acc.Reload()
    return {t: [e.value for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}


def losses(tags: dict) -> tuple[float, float] | None:
    if "pretrain/loss_qvalue" not in tags or "train/loss_qvalue" not in tags:
        return None
    return tags["pretrain/loss_qvalue"][-1], float(np.mean(tags["train/loss_qvalue"]))


def main(root: str, oracle: str | None = None) -> None:
    folders = {m: {s: Path(root) / f"seed{s}" / "modes" / m for s in range(5)} for m in MODES}
    if oracle:
        folders["oracle"] = {s: Path(oracle) / f"seed{s}" for s in range(5)}
    print(f"{'mode':16s} {'seeds':10s} {'pre-training end':>18s} {'online mean':>12s}  "
          "per seed (pre-training / online)")
    tags = {m: {s: scalars(f) for s, f in per_seed.items() if f.is_dir()} for m, per_seed in folders.items()}
    for mode, per_seed in tags.items():
        got = {s: v for s, t in per_seed.items() if (v := losses(t)) is not None}
        if not got:
            continue
        pre, onl = np.array([v[0] for v in got.values()]), np.array([v[1] for v in got.values()])
        cells = ", ".join(f"{s}: {p:.3g} / {o:.3g}" for s, (p, o) in got.items())
        print(f"{mode:16s} {','.join(map(str, got)):10s} {pre.mean():18.3g} {onl.mean():12.3g}  {cells}")
    print(f"\n{'mode':16s} {'reward trained on, first -> last':>34s} {'raw reward, first -> last':>28s}")
    for mode, per_seed in tags.items():
        runs = [t for t in per_seed.values() if "shaping/reward_mean" in t]
        if not runs:
            continue
        first, last = (np.mean([t["shaping/reward_mean"][i] for t in runs]) for i in (0, -1))
        raw_first, raw_last = (np.mean([t["shaping/reward_raw_mean"][i] for t in runs]) for i in (0, -1))
        print(f"{mode:16s} {first:22.2f} -> {last:6.2f} {raw_first:19.2f} -> {raw_last:6.2f}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
