"""Blend two sub-policies into *your own* TorchRL pipeline: ``ValueShaping`` as one more env transform.

    python examples/torchrl_pipeline.py [--subpolicies DIR] [--frames 400]

The sub-policies are ordinary blend_rl run folders (``python train.py experiment=sac_gym env=pusher
env.subreward=reach``, and ``push``); without them in ``DIR`` (default ``outputs/examples``) this trains two tiny
ones first. The pipeline below is plain TorchRL (GymEnv, a collector, a replay buffer, TorchRL's ``SACLoss``):
the only blend_rl parts are ``load_policy`` (frozen sub-policies from their folders) and the ``ValueShaping``
transform, which rewrites ``("next", "reward")`` to ``r + gamma Phi(s') - Phi(s)`` with ``Phi = V_reach + V_push``
and keeps the env's own reward in ``("next", "reward_raw")``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from common import subpolicy_runs
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, DoubleToFloat, GymEnv, StepCounter, TransformedEnv
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

from blend_rl.neural import load_policy
from blend_rl.shaping import ValueShaping

GAMMA = 0.99  # the composite's discount: the sub-policies were trained with the same one (load_policy checks it)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subpolicies", type=Path, default=Path("outputs/examples"))
    parser.add_argument("--frames", type=int, default=400)
    args = parser.parse_args()
    torch.manual_seed(0)

    # 1. frozen sub-policies from their run folders -> one potential-based shaping transform
    runs = subpolicy_runs(args.subpolicies)
    values = [load_policy(run, gamma=GAMMA).soft_value(n_samples=4) for run in runs]
    shaping = ValueShaping(values, gamma=GAMMA, mode="value")

    # 2. your own env, with shaping as its last transform (evaluate on an env without it)
    env = TransformedEnv(GymEnv("Pusher-v5"), Compose(DoubleToFloat(), StepCounter(100), shaping))
    obs_dim, act_dim = env.observation_spec["observation"].shape[-1], env.action_spec.shape[-1]

    # 3. your own agent: TorchRL's SAC, built the usual way
    net = torch.nn.Sequential(
        MLP(in_features=obs_dim, out_features=2 * act_dim, num_cells=[64, 64]), NormalParamExtractor()
    )
    actor = ProbabilisticActor(
        TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=env.action_spec,
        distribution_class=TanhNormal,
        return_log_prob=True,
    )
    critic = ValueOperator(
        MLP(in_features=obs_dim + act_dim, out_features=1, num_cells=[64, 64]), in_keys=["observation", "action"]
    )
    loss = SACLoss(actor, critic, num_qvalue_nets=2, fixed_alpha=True, alpha_init=0.2)
    loss.make_value_estimator(gamma=GAMMA)
    target = SoftUpdate(loss, tau=0.005)
    optim = torch.optim.Adam(loss.parameters(), lr=3e-4)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(args.frames), batch_size=64)
    collector = Collector(
        env, actor, frames_per_batch=50, total_frames=args.frames, auto_register_policy_transforms=False
    )

    for batch in collector:  # the reward in every stored transition is already shaped
        buffer.extend(batch.reshape(-1))
        raw, shaped = batch["next", "reward_raw"].mean().item(), batch["next", "reward"].mean().item()
        if len(buffer) >= 100:
            out = loss(buffer.sample())
            optim.zero_grad()
            (out["loss_actor"] + out["loss_qvalue"]).backward()
            optim.step()
            target.step()
        print(
            f"frames {len(buffer):4d}: mean env reward {raw:8.3f}, shaped {shaped:8.3f}, "
            f"mean gamma*Phi(s')-Phi(s) {(batch['next', 'shaping', 'term']).mean().item():8.3f}"
        )
    collector.shutdown()


if __name__ == "__main__":
    main()
