"""How large the value-shaping term is next to the reward along good performances (RESULTS.md, drum blending).

    python docs/results/drum/blend_subskill/shaping_term.py outputs/drum_blend5 outputs/drum_blend5_sub

For each blend folder (its ``seed0/subpolicies/{snare,tom}``) builds the training env of ``experiment=drum_blend
shaping.modes=[value]`` with those sub-policies' ``ValueShaping`` (the same factory the runs use), plays 3 training
episodes (random scores, env seed 3) with the shipped policy (``data/drum/policy``, deterministic), and prints the
per-step raw reward, ``Phi`` and the shaping term ``gamma Phi(s') - Phi(s)``: mean, standard deviation, their
correlation and the standard deviation of the shaped reward the composite learner would see.

It also measures how much of the composite task's soft value ``Phi`` explains, which is what decides whether the
shaping helps: the shaped critic learns ``Q - Phi`` (Ng et al.; the MaxEnt proof), an easier target than ``Q`` only
where ``Phi`` follows ``V*``. The shipped policy's own soft value ``V(s)`` (its critics, the estimator ``Phi`` uses)
stands in for ``V*``; printed: the standard deviation of ``V`` and of ``V - Phi`` over the visited states, their
correlation, the fraction of ``V``'s variance that the best scaled potential ``b Phi`` removes, and each
sub-policy's ``V_i``: its standard deviation and correlation with ``V``.
"""

import sys
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import ExplorationType, set_exploration_type

from blend_rl.neural.checkpoint import load_policy
from blend_rl.neural.envs import env_signature, make_env
from blend_rl.schema import register_configs
from blend_rl.shaping.factory import make_value_shaping, soft_value_of

REPO = Path(__file__).resolve().parents[4]


PADS = ("snare", "tom")


def blend_shaping(root: str, mode: str, *overrides: str):
    """``(cfg, train-env transforms, sub-policy run folders)`` of ``experiment=drum_blend shaping.modes=[<mode>]``
    with ``root``'s seed-0 sub-policies, built by the factory the runs use (also for log_policy_term.py)."""
    runs = [f"{root}/seed0/subpolicies/{pad}" for pad in PADS]
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=drum_blend", f"shaping.modes=[{mode}]",
                                           f"shaping.subpolicies=[{','.join(runs)}]", "env.eval_video_s=0",
                                           *overrides])
    probe = make_env(cfg.env)
    sig = env_signature(probe)
    probe.close()
    transforms, _ = make_value_shaping(cfg, env_signature=sig, load_policy=load_policy)
    return cfg, transforms, runs


def main(roots: list[str]) -> None:
    register_configs()
    policy = load_policy(REPO / "data" / "drum" / "policy")
    for root in roots:
        cfg, transforms, runs = blend_shaping(root, "value")
        k = int(cfg.shaping.n_samples)  # the estimator Phi uses, for V and each V_i too
        v_ship = soft_value_of(policy, k)
        v_subs = [soft_value_of(load_policy(run), k) for run in runs]
        env = make_env(cfg.env, seed=3, transforms=transforms)
        raw, term, phi, v, vi = [], [], [], [], []
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            for _ in range(3):
                td = env.rollout(2000, policy.actor, break_when_any_done=True)
                nxt = td["next"]
                # on the states s themselves, as "phi" is Phi(s) ("phi_next", Phi(s'), is 0 at a terminal state)
                v.append(v_ship.value(td["observation"]).flatten())
                vi.append(torch.stack([f.value(td["observation"]).flatten() for f in v_subs]))
                raw.append(nxt["reward_raw"].flatten())
                term.append(nxt["shaping", "term"].flatten())
                phi.append(nxt["shaping", "phi"].flatten())
        env.close()
        r, t, p, w = (torch.cat(x).numpy() for x in (raw, term, phi, v))
        vi = torch.cat(vi, dim=1).numpy()
        assert np.allclose(vi.sum(0), p, atol=1e-3), "Phi is not V_snare + V_tom: the shaping factory changed?"
        b = np.cov(w, p)[0, 1] / p.var(ddof=1)  # least-squares scale of Phi against V (with an intercept)
        print(f"{root}: {len(r)} steps; raw reward mean {r.mean():.2f} std {r.std():.2f} | Phi mean {p.mean():.1f} "
              f"std {p.std():.1f} | shaping term mean {t.mean():.2f} std {t.std():.2f} | corr(term, raw) "
              f"{np.corrcoef(t, r)[0, 1]:.2f} | shaped reward std {(r + t).std():.2f}")
        print(f"  composite soft value V (shipped policy's critics) std {w.std():.1f} | V - Phi std "
              f"{(w - p).std():.1f} | corr(V, Phi) {np.corrcoef(w, p)[0, 1]:.2f} | best scale b {b:.2f} removes "
              f"{1 - (w - b * p).var() / w.var():.0%} of V's variance (b = 1: {1 - (w - p).var() / w.var():.0%})")
        print("  " + " | ".join(f"V_{pad} std {x.std():.1f}, corr(V, V_{pad}) {np.corrcoef(w, x)[0, 1]:.2f}"
                                for pad, x in zip(PADS, vi, strict=True)))


if __name__ == "__main__":
    main(sys.argv[1:] or ["outputs/drum_blend5", "outputs/drum_blend5_sub"])
