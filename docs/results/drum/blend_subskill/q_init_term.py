"""What the warm start hands the learner: ``sum_i Q_i`` against the composite task's Q (RESULTS.md, drum blending).

    python docs/results/drum/blend_subskill/q_init_term.py outputs/drum_blend5_sub

``shaping=q_init`` starts the composite critic at ``Q_prior = Q_snare + Q_tom`` (the blend folder's seed-0
sub-policies) and learns the residual ``Q - Q_prior``; its actor first follows ``grad_a Q_prior``. Unlike a
potential it carries an action ranking, so what matters is whether that ranking is the task's. The shipped policy's
own critics (``data/drum/policy``, trained on the full task at the full budget) stand in for the task's ``Q``. Along
3 training episodes played by the shipped policy (random scores, env seed 3, deterministic, as shaping_term.py),
prints:

* at the played ``(s, a)``: the standard deviation of ``Q`` and of the residual ``Q - Q_prior`` the warm-started
  critic must learn, and their correlation;
* the action ranking at each state: ``Q`` and ``Q_prior`` of 32 actions drawn from the shipped actor (stochastic)
  plus 32 uniform ones, their Spearman rank correlation within the state, mean over states (1: the same ranking),
  and the same over the 32 actor actions alone (near-good actions: the ranking that refines a policy);
* the direction the actor is pushed: the cosine between ``grad_a Q`` and ``grad_a Q_prior`` at the played action,
  mean over states, and the fraction of states where it is positive.
"""

import sys
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from scipy.stats import spearmanr
from torchrl.envs.utils import ExplorationType, set_exploration_type

from blend_rl.neural.checkpoint import load_policy
from blend_rl.neural.envs import make_env
from blend_rl.schema import register_configs
from blend_rl.shaping.baselines import SumQPrior

REPO = Path(__file__).resolve().parents[4]
PADS = ("snare", "tom")
N_ACTIONS = 32


def main(root: str) -> None:
    register_configs()
    torch.manual_seed(0)
    policy = load_policy(REPO / "data" / "drum" / "policy")
    prior = SumQPrior([load_policy(f"{root}/seed0/subpolicies/{pad}") for pad in PADS])
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=drum_blend", "shaping.modes=[none]", "env.eval_video_s=0"])
    env = make_env(cfg.env, seed=3)
    obs, act = [], []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(3):
            td = env.rollout(2000, policy.actor, break_when_any_done=True)
            obs.append(td["observation"])
            act.append(td["action"])
    env.close()
    obs, act = torch.cat(obs), torch.cat(act)
    q, qp = policy.q(obs, act).numpy(), prior(obs, act).detach().numpy()
    print(f"{root}: {len(q)} steps played by the shipped policy")
    print(f"  at the played (s, a): Q std {q.std():.1f} (mean {q.mean():.1f}) | Q_prior std {qp.std():.1f} (mean "
          f"{qp.mean():.1f}) | residual Q - Q_prior std {(q - qp).std():.1f} | corr(Q, Q_prior) "
          f"{np.corrcoef(q, qp)[0, 1]:.2f}")
    low = torch.tensor(policy.signature["action_low"])
    high = torch.tensor(policy.signature["action_high"])
    ranks, near = [], []
    with torch.no_grad():
        for s in obs:
            cands = torch.cat([policy.sample(s[None], N_ACTIONS)[:, 0],
                               low + (high - low) * torch.rand(N_ACTIONS, len(low))])
            s_rep = s.expand(len(cands), -1)
            qa, qb = policy.q(s_rep, cands).numpy(), prior(s_rep, cands).numpy()
            ranks.append(spearmanr(qa, qb).statistic)
            near.append(spearmanr(qa[:N_ACTIONS], qb[:N_ACTIONS]).statistic)
    ranks, near = np.array(ranks), np.array(near)
    a = act.clone().requires_grad_(True)
    g = torch.autograd.grad(policy.q_differentiable(obs, a).sum(), a)[0]
    a = act.clone().requires_grad_(True)
    gp = torch.autograd.grad(prior(obs, a).sum(), a)[0]
    cos = torch.nn.functional.cosine_similarity(g, gp, dim=-1).numpy()
    print(f"  action ranking within a state (Spearman, {2 * N_ACTIONS} actions: the shipped actor's and uniform): "
          f"mean {np.nanmean(ranks):.2f}, median {np.nanmedian(ranks):.2f}, below 0 at {np.mean(ranks < 0):.0%} of "
          f"states; over the actor's {N_ACTIONS} alone: mean {np.nanmean(near):.2f}, median {np.nanmedian(near):.2f}")
    print(f"  cos(grad_a Q, grad_a Q_prior) at the played action: mean {cos.mean():.2f}, median "
          f"{np.median(cos):.2f}, > 0 at {np.mean(cos > 0):.0%} of states")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "outputs/drum_blend5_sub")
