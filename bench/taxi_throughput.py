"""Throughput of tabular soft Q-learning: our vectorised learner against the same learner on a plain gymnasium loop.

    python bench/taxi_throughput.py [--steps 200000]

Both run the identical algorithm (Boltzmann exploration, soft Bellman target, visit-count learning rate) on Taxi
with the wall penalty, on one core. The peer steps gymnasium's ``Taxi-v4`` (through our reward-term wrapper) one
transition at a time, as a plain Python training loop would. Ours steps many learners at once through
``VecTabularEnv`` (the learner never reads the model): here 10 seeds x 5 learning modes, the shape of the Taxi
benchmark. The last line is the ratio.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
torch.set_num_threads(1)

from blend_rl.envs.tabular import VecTabularEnv  # noqa: E402
from blend_rl.envs.taxi import build_taxi_model, make_taxi_env  # noqa: E402
from blend_rl.shaping.potentials import plain_spec  # noqa: E402
from blend_rl.tabular.soft_q import TabularSoftQ, train_soft_q  # noqa: E402

ALPHA, GAMMA = 0.1, 0.99


def ours(steps_total: int, n_learners: int) -> float:
    model = build_taxi_model()
    spec = plain_spec(torch.ones(n_learners, 4, dtype=torch.float64), 500, 6, GAMMA).numpy()
    learner = TabularSoftQ(np.zeros((n_learners, 500, 6)), ALPHA, GAMMA, lr_schedule="visit", lr_power=0.5)
    rngs = [np.random.default_rng(i) for i in range(n_learners)]
    env = VecTabularEnv(model, n_learners, rngs, np.arange(n_learners))
    steps = steps_total // n_learners
    t0 = time.perf_counter()
    train_soft_q(
        learner,
        env,
        spec,
        steps,
        [np.random.default_rng(100 + i) for i in range(n_learners)],
        eval_every=10**12,
        streams=np.arange(n_learners),
    )
    return steps * n_learners / (time.perf_counter() - t0)


def gymnasium_loop(steps: int) -> float:
    env = make_taxi_env()
    rng = np.random.default_rng(0)
    q = np.zeros((500, 6))
    n = np.zeros((500, 6))
    s, _ = env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        logits = q[s] / ALPHA
        a = int(np.argmax(logits + rng.gumbel(size=6)))
        s2, r, term, trunc, _ = env.step(a)
        m = q[s2].max()
        v = m + ALPHA * np.log(np.exp((q[s2] - m) / ALPHA).sum())
        n[s, a] += 1
        q[s, a] += (r + GAMMA * (not term) * v - q[s, a]) / np.sqrt(n[s, a])
        s = s2
        if term or trunc:
            s, _ = env.reset()
    return steps / (time.perf_counter() - t0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200_000, help="env steps per measurement and side")
    ap.add_argument("--learners", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    mine, peer = [], []
    for _ in range(args.repeats):  # alternate, so drift of the machine hits both sides alike
        mine.append(ours(args.steps, args.learners))
        peer.append(gymnasium_loop(args.steps // 4))
    single = ours(args.steps // 4, 1)
    print(f"gymnasium Taxi loop (1 learner):        {np.median(peer):>12,.0f} env steps/s")
    print(f"blend_rl VecTabularEnv (1 learner):     {single:>12,.0f} env steps/s")
    print(f"blend_rl VecTabularEnv ({args.learners} learners):   {np.median(mine):>12,.0f} env steps/s")
    print(f"ours/gymnasium env steps/s ratio: {np.median(mine) / np.median(peer):.1f}")


if __name__ == "__main__":
    main()
