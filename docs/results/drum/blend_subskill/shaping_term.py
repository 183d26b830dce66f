"""How large the value-shaping term is next to the reward along good performances (RESULTS.md, drum blending).

    python docs/results/drum/blend_subskill/shaping_term.py outputs/drum_blend5 outputs/drum_blend5_sub

For each blend folder (its ``seed0/subpolicies/{snare,tom}``) builds the training env of ``experiment=drum_blend
shaping.modes=[value]`` with those sub-policies' ``ValueShaping`` (the same factory the runs use), plays 3 training
episodes (random scores, env seed 3) with the shipped policy (``data/drum/policy``, deterministic), and prints the
per-step raw reward, ``Phi`` and the shaping term ``gamma Phi(s') - Phi(s)``: mean, standard deviation, their
correlation and the standard deviation of the shaped reward the composite learner would see.
"""

import sys
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import ExplorationType, set_exploration_type

from blend_rl.config import register_configs
from blend_rl.neural.checkpoint import load_policy
from blend_rl.neural.envs import env_signature, make_env
from blend_rl.shaping.factory import make_value_shaping

REPO = Path(__file__).resolve().parents[4]


def main(roots: list[str]) -> None:
    register_configs()
    policy = load_policy(REPO / "data" / "drum" / "policy")
    for root in roots:
        subs = f"[{root}/seed0/subpolicies/snare,{root}/seed0/subpolicies/tom]"
        with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
            cfg = compose("config", overrides=["experiment=drum_blend", "shaping.modes=[value]",
                                               f"shaping.subpolicies={subs}", "env.eval_video_s=0"])
        probe = make_env(cfg.env)
        sig = env_signature(probe)
        probe.close()
        transforms, _ = make_value_shaping(cfg, env_signature=sig)
        env = make_env(cfg.env, seed=3, transforms=transforms)
        raw, term, phi = [], [], []
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            for _ in range(3):
                nxt = env.rollout(2000, policy.actor, break_when_any_done=True)["next"]
                raw.append(nxt["reward_raw"].flatten())
                term.append(nxt["shaping", "term"].flatten())
                phi.append(nxt["shaping", "phi"].flatten())
        env.close()
        r, t, p = (torch.cat(x).numpy() for x in (raw, term, phi))
        print(f"{root}: {len(r)} steps; raw reward mean {r.mean():.2f} std {r.std():.2f} | Phi mean {p.mean():.1f} "
              f"std {p.std():.1f} | shaping term mean {t.mean():.2f} std {t.std():.2f} | corr(term, raw) "
              f"{np.corrcoef(t, r)[0, 1]:.2f} | shaped reward std {(r + t).std():.2f}")


if __name__ == "__main__":
    main(sys.argv[1:] or ["outputs/drum_blend5", "outputs/drum_blend5_sub"])
