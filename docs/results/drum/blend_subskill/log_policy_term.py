"""Why ``shaping=log_policy`` stops striking (RESULTS.md, drum blending): its reward against its own premise.

    python docs/results/drum/blend_subskill/log_policy_term.py outputs/drum_blend5_sub

``log_policy`` replaces the reward by ``sum_i alpha log pi_i(a|s)``, which equals the value-shaped reward only where
each sub-policy is the Boltzmann policy of its own critic, ``alpha log pi_i(a|s) = Q_i(s,a) - V_i(s)``. On the
composite learner's demonstration transitions (the first 16 of ``algo.demos``, replayed through the training env of
``experiment=drum_blend shaping.modes=[log_policy]`` exactly as a run replays them) this prints the reward the
learner pre-trains on next to the raw reward, and per sub-policy both sides of that identity: ``alpha log pi_i`` of
the demonstrated action and its own critics' soft advantage ``Q_i - V_i`` (``V_i`` by the estimator ``Phi`` uses).

Last, the reward of ``shaping=advantage``, ``sum_i (Q_i - V_i)``, against what it stands for: with exact soft
values in this deterministic simulator it equals the value-shaped reward ``r + gamma Phi(s') - Phi(s)``, ``Phi =
sum_i V_i`` (printed: their correlation, and with the raw reward ``r``).
"""

import sys

import numpy as np
import torch
from shaping_term import PADS, blend_shaping  # this folder (a script's folder is on sys.path)

from blend_rl.neural.checkpoint import load_policy
from blend_rl.neural.demos import demo_buffer
from blend_rl.schema import register_configs
from blend_rl.shaping.factory import soft_value_of


def stats(x: np.ndarray) -> str:
    return f"median {np.median(x):.2f} mean {x.mean():.2f} 1st percentile {np.percentile(x, 1):.1f}"


def main(root: str) -> None:
    register_configs()
    cfg, transforms, runs = blend_shaping(root, "log_policy", "experiment_name=neural", "algo.demo_limit=16")
    rb = demo_buffer(cfg, transforms=transforms)
    data = rb.storage.get(slice(0, len(rb)))
    obs, act = data["observation"], data["action"]
    shaped, raw = data["next", "reward"].flatten().numpy(), data["next", "reward_raw"].flatten().numpy()
    print(f"{root}: {len(shaped)} demonstration transitions; raw reward mean {raw.mean():.2f} std {raw.std():.2f} | "
          f"log_policy reward {stats(shaped)} (min {shaped.min():.0f})")
    adv_sum = phi = phi_next = 0
    for pad, run in zip(PADS, runs, strict=True):
        policy = load_policy(run)
        value = soft_value_of(policy, int(cfg.shaping.n_samples))
        with torch.no_grad():
            alpha_logp = (policy.alpha * policy.log_prob(obs, act)).flatten().numpy()
            v = value.value(obs).flatten().numpy()
            adv = policy.q(obs, act).flatten().numpy() - v
            phi, phi_next = phi + v, phi_next + value.value(data["next", "observation"]).flatten().numpy()
        adv_sum = adv_sum + adv
        print(f"  {pad}: alpha log pi {stats(alpha_logp)} | Q - V {stats(adv)} | "
              f"corr {np.corrcoef(alpha_logp, adv)[0, 1]:.2f}")
    not_done = 1.0 - data["next", "terminated"].flatten().float().numpy()
    value_shaped = raw + float(cfg.algo.gamma) * not_done * phi_next - phi
    print(f"  advantage reward sum_i (Q_i - V_i): {stats(adv_sum)}, std {adv_sum.std():.2f} | value-shaped reward "
          f"{stats(value_shaped)}, std {value_shaped.std():.2f} | corr(advantage, value-shaped) "
          f"{np.corrcoef(adv_sum, value_shaped)[0, 1]:.2f} | corr(advantage, raw) "
          f"{np.corrcoef(adv_sum, raw)[0, 1]:.2f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "outputs/drum_blend5_sub")
