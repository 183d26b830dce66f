"""Control steps per second of blend_rl/DrumKit-v0 beside gymnasium's Pusher-v5, in one process.

Random actions, the same number of steps for both, alternated a few rounds so background load hits both
alike. Each DrumKit control step is 10 physics steps of 1 ms plus hit detection and the reward; a Pusher
step is 5 physics steps of 10 ms. Run: ``python bench/drumkit_steps.py [--steps N] [--rounds R] [--skills]``
(``--skills`` adds synthetic stroke ProMPs so the Eq. 6.1 term is computed too).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import blend_rl.envs.drumkit as drumkit  # noqa: E402


def synthetic_skills(dof: int = 7, n_promps: int = 3, n_basis: int = 8):
    """Stroke ProMPs around each pad's strike posture (for timing only; not fitted to real strokes)."""
    import torch

    from blend_rl.envs.drumkit.skills import StrokeSkills
    from blend_rl.envs.drumkit.wam import KitSpec, strike_postures
    from blend_rl.promp import ProMP

    rng = np.random.default_rng(0)
    kit = KitSpec(dof=dof)
    promps = {}
    for pad in kit.pad_names:
        above, _ = strike_postures(kit, pad)
        lst = []
        for _ in range(n_promps):
            w = np.repeat(above[None, :, None], 8, 0).repeat(n_basis, 2) + 0.05 * rng.standard_normal((8, dof, n_basis))
            lst.append(ProMP.from_weights(torch.tensor(w.reshape(8, -1)), dof, n_basis, cov_reg=1e-3, sigma_y=1e-4))
        promps[pad] = lst
    return StrokeSkills(promps)


def run(env: gym.Env, n_steps: int, seed: int) -> float:
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--skills", action="store_true", help="include the ProMP (Eq. 6.1) reward term")
    args = parser.parse_args()

    kwargs = {"skills": synthetic_skills()} if args.skills else {}
    drum = gym.make(drumkit.ENV_ID, **kwargs).unwrapped  # unwrapped: no passive-checker/order wrappers
    pusher = gym.make("Pusher-v5").unwrapped
    rates: dict[str, list[float]] = {"DrumKit-v0": [], "Pusher-v5": []}
    for r in range(args.rounds):
        rates["DrumKit-v0"].append(run(drum, args.steps, seed=r))
        rates["Pusher-v5"].append(run(pusher, args.steps, seed=r))
        drum_r, push_r = rates["DrumKit-v0"][-1], rates["Pusher-v5"][-1]
        print(f"round {r}: DrumKit-v0 {drum_r:8.0f} steps/s   Pusher-v5 {push_r:8.0f} steps/s")
    med = {k: float(np.median(v)) for k, v in rates.items()}
    label = "with ProMP term" if args.skills else "no skills"
    print(f"DrumKit-v0 ({label}): {med['DrumKit-v0']:.0f} control steps/s (median of {args.rounds})")
    print(f"Pusher-v5: {med['Pusher-v5']:.0f} steps/s (median of {args.rounds})")
    print(f"ratio DrumKit/Pusher: {med['DrumKit-v0'] / med['Pusher-v5']:.2f}")
    drum.close()
    pusher.close()


if __name__ == "__main__":
    main()
