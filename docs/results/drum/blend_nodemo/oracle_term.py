"""Is the oracle potential an oracle where a learner without demonstrations plays? (RESULTS.md, drum blending)

    python docs/results/drum/blend_nodemo/oracle_term.py outputs/drum_blend_nodemo/seed0/modes/none ...

The oracle potential ``Phi`` is the shipped policy's own soft value ``V(s)`` (its critics, with the estimator that
the runs' ``ValueShaping`` uses). It can only give a head start where it is right. Its critics were trained on the
states the shipped policy and its demonstrations visit; this script measures how consistent they are elsewhere.
For each player (the shipped policy, deterministic, as in ``shaping_term.py``; then each given run folder's final
policy, sampling its actions as it did while training) it plays 3 training episodes (random scores, env seed 3,
the env of ``experiment=drum_sac``) and prints, over the visited transitions, the raw reward's standard deviation
and the shipped critics' soft Bellman residual ``delta = r + gamma (1 - terminated) V(s') - Q(s, a)``: its mean
absolute value and standard deviation (exact soft values give ``delta = 0`` in this deterministic simulator; ``V``
is an ``n_samples``-action estimate, so a little residual is expected everywhere), plus the mean and standard
deviation of ``Phi`` on the visited states.
"""

import sys
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import ExplorationType, set_exploration_type

from blend_rl.neural.checkpoint import load_policy
from blend_rl.neural.envs import make_env
from blend_rl.schema import register_configs
from blend_rl.shaping.factory import soft_value_of

REPO = Path(__file__).resolve().parents[4]


def main(runs: list[str]) -> None:
    register_configs()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=drum_sac", "env.eval_video_s=0"])
    oracle = load_policy(REPO / "data" / "drum" / "policy")
    phi = soft_value_of(oracle, int(cfg.shaping.n_samples))
    players = [("shipped policy (deterministic)", oracle, ExplorationType.DETERMINISTIC)]
    players += [(run, load_policy(run), ExplorationType.RANDOM) for run in runs]
    for name, player, exploration in players:
        env = make_env(cfg.env, seed=3)
        torch.manual_seed(0)  # the learners' action samples
        rows = []
        with torch.no_grad(), set_exploration_type(exploration):
            for _ in range(3):
                rows.append(env.rollout(2000, player.actor, break_when_any_done=True))
        env.close()
        td = torch.cat(rows)
        obs, act, nxt = td["observation"], td["action"], td["next"]
        r = nxt["reward"].flatten()
        alive = 1.0 - nxt["terminated"].flatten().float()
        with torch.no_grad():
            v, v_next, q = phi.value(obs).flatten(), phi.value(nxt["observation"]).flatten(), oracle.q(obs, act)
        delta = (r + oracle.gamma * alive * v_next - q.flatten()).numpy()
        print(f"{name}: {len(r)} steps | raw reward std {r.std():.2f} | Phi mean {v.mean():.1f} std {v.std():.1f} | "
              f"soft Bellman residual |delta| mean {np.abs(delta).mean():.2f}, std {delta.std():.2f}, "
              f"95th percentile of |delta| {np.percentile(np.abs(delta), 95):.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
