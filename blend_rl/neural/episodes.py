"""Episodes in the loop: :func:`evaluate` (deterministic episodes on the eval env, with :func:`on_env_device` for a
policy on another device) and :class:`EpisodeTracker` (the returns of the training episodes as the collector
finishes them)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from blend_rl.neural.envs import RAW_REWARD_KEY, TERMS_KEY, time_limit

__all__ = ["EpisodeTracker", "evaluate", "on_env_device"]


def on_env_device(policy, env: EnvBase):
    """``policy`` as the CPU env's rollout needs it: as it is when both share a device, else a wrapper that moves
    each step's tensordict to the policy's device and the result back (one transfer each way per step)."""
    param = next(iter(policy.parameters()), None) if hasattr(policy, "parameters") else None
    if param is None or param.device == env.device:
        return policy
    device, env_device = param.device, env.device
    return lambda td: policy(td.to(device)).to(env_device)


@torch.no_grad()
def evaluate(policy, env: EnvBase, episodes: int) -> dict:
    """Mean return, full-reward return (sum of all terms) and length of ``episodes`` deterministic episodes."""
    limit = time_limit(env)
    policy = on_env_device(policy, env)
    returns, full, lengths = [], [], []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(int(episodes)):
            td = env.rollout(limit, policy, break_when_any_done=True)
            nxt = td.get("next")
            returns.append(float(nxt.get("reward").sum()))
            terms = nxt.get(TERMS_KEY, None)
            full.append(
                float(sum(v.sum() for v in terms.values())) if terms is not None and len(terms.keys()) else returns[-1]
            )
            lengths.append(int(td.shape[-1]))
    n = max(len(returns), 1)
    return {"return": sum(returns) / n, "return_full": sum(full) / n, "length": sum(lengths) / n}


# ------------------------------------------------------------------------------------------- episode statistics


class EpisodeTracker:
    """Running returns of the episodes in flight in the collector's envs; reports each one that finishes.

    Returns are of the reward the learner trains on before any shaping (``reward_raw`` when a collector-side
    shaping transform kept it), plus the full env reward (sum of all terms) and, when shaped, the shaped return.
    """

    def __init__(self):
        self.running: dict[int, list[float]] = {}

    def add(self, batch: TensorDictBase) -> list[dict]:
        rows = batch if batch.ndim == 2 else batch.unsqueeze(0)
        nxt = rows.get("next")
        shaped = nxt.get(RAW_REWARD_KEY, None) is not None
        raw = (nxt.get(RAW_REWARD_KEY) if shaped else nxt.get("reward")).reshape(rows.shape).tolist()
        rew = nxt.get("reward").reshape(rows.shape).tolist()
        terms = nxt.get(TERMS_KEY, None)
        full = (
            sum(v for v in terms.values()).reshape(rows.shape).tolist()
            if terms is not None and len(terms.keys())
            else raw
        )
        done = nxt.get("done").reshape(rows.shape).tolist()
        finished = []
        for i in range(rows.shape[0]):
            acc = self.running.setdefault(i, [0.0, 0.0, 0.0, 0])
            for r, f, s, d in zip(raw[i], full[i], rew[i], done[i], strict=True):
                acc[0] += r
                acc[1] += f
                acc[2] += s
                acc[3] += 1
                if d:
                    ep = {"return": acc[0], "return_full": acc[1], "length": acc[3]}
                    if shaped:
                        ep["return_shaped"] = acc[2]
                    finished.append(ep)
                    acc[:] = [0.0, 0.0, 0.0, 0]
        return finished
