"""How hard each learner's critic target is to fit: its TD loss per mode (RESULTS.md, drum blending).

    python docs/results/drum/blend_subskill/critic_loss.py outputs/drum_blend5_sub [outputs/drum_blend_oracle]

For every learning mode of the blend folder (``seed<s>/modes/<mode>``; the oracle folder's ``seed<s>`` as
``oracle``) reads TensorBoard's ``pretrain/loss_qvalue`` (its last value, after the demonstration pre-training) and
``train/loss_qvalue`` (mean over the online phase) and prints them per seed and on the mean over seeds. Shaping
changes the critic's regression target (``Q - Phi`` instead of ``Q``) and nothing else in these paired runs, so a
higher loss says the shaped target is the harder one for the same network and data.
"""

import sys
from pathlib import Path

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

MODES = ("none", "value", "value_corrected", "log_policy", "advantage")


def losses(folder: Path) -> tuple[float, float] | None:
    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    acc.Reload()
    tags = acc.Tags()["scalars"]
    if "pretrain/loss_qvalue" not in tags or "train/loss_qvalue" not in tags:
        return None
    return acc.Scalars("pretrain/loss_qvalue")[-1].value, float(np.mean([e.value for e in
                                                                       acc.Scalars("train/loss_qvalue")]))


def main(root: str, oracle: str | None = None) -> None:
    folders = {m: {s: Path(root) / f"seed{s}" / "modes" / m for s in range(5)} for m in MODES}
    if oracle:
        folders["oracle"] = {s: Path(oracle) / f"seed{s}" for s in range(5)}
    print(f"{'mode':16s} {'seeds':10s} {'pre-training end':>18s} {'online mean':>12s}  "
          "per seed (pre-training / online)")
    for mode, per_seed in folders.items():
        got = {s: v for s, f in per_seed.items() if f.is_dir() and (v := losses(f)) is not None}
        if not got:
            continue
        pre, onl = np.array([v[0] for v in got.values()]), np.array([v[1] for v in got.values()])
        cells = ", ".join(f"{s}: {p:.3g} / {o:.3g}" for s, (p, o) in got.items())
        print(f"{mode:16s} {','.join(map(str, got)):10s} {pre.mean():18.3g} {onl.mean():12.3g}  {cells}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
