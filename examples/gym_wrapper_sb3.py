"""Blend two sub-policies without blend_rl's loop: a ``gymnasium.Wrapper`` for Stable-Baselines3 (or CleanRL).

    pip install -e ".[bench]" -c constraints.txt     # Stable-Baselines3
    python examples/gym_wrapper_sb3.py [--subpolicies DIR] [--timesteps 300]

The sub-policies are ordinary blend_rl run folders (without them in ``DIR``, default ``outputs/examples``, two tiny
ones are trained first). ``PotentialShaping`` gives the env the reward ``r + gamma Phi(s') - Phi(s)``,
``Phi = V_reach + V_push`` (the soft values of the frozen sub-policies, the numbers blend_rl's ``ValueShaping``
uses), and reports the env's own reward as ``info["reward_raw"]``; any gymnasium learner can then train on it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
from common import subpolicy_runs

from blend_rl.neural import load_policy
from blend_rl.shaping import PotentialShaping

GAMMA = 0.99


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subpolicies", type=Path, default=Path("outputs/examples"))
    parser.add_argument("--timesteps", type=int, default=300)
    args = parser.parse_args()
    try:
        from stable_baselines3 import SAC
    except ImportError:
        raise SystemExit('this example needs Stable-Baselines3: pip install -e ".[bench]" -c constraints.txt') from None

    policies = [load_policy(run, gamma=GAMMA) for run in subpolicy_runs(args.subpolicies)]
    env = PotentialShaping.from_policies(gym.make("Pusher-v5"), policies, gamma=GAMMA)
    obs, _ = env.reset(seed=0)
    _, shaped, *_, info = env.step(env.action_space.sample())
    print(f"first step: env reward {info['reward_raw']:.3f}, shaped {shaped:.3f}, Phi(s0) {info['shaping_phi']:.3f}")

    model = SAC(
        "MlpPolicy",
        env,
        gamma=GAMMA,
        learning_starts=100,
        batch_size=64,
        seed=0,
        policy_kwargs={"net_arch": [64, 64]},
        verbose=0,
    )
    model.learn(total_timesteps=args.timesteps)
    print(f"SAC trained {model.num_timesteps} steps on the shaped Pusher-v5")


if __name__ == "__main__":
    main()
