import sys
import numpy as np
import torch
from shaping_term import PADS, blend_shaping
from blend_rl.config import register_configs
from blend_rl.neural.checkpoint import load_policy
from blend_rl.neural.demos import demo_buffer
from blend_rl.shaping.factory import soft_value_of

register_configs()
root = sys.argv[1]
cfg, transforms, runs = blend_shaping(root, "value", "experiment_name=neural", "algo.demo_limit=16")
rb = demo_buffer(cfg, transforms=transforms)
d = rb.storage.get(slice(0, len(rb)))
obs, act = d["observation"], d["action"]
rv = d["next", "reward"].flatten().numpy(); r = d["next", "reward_raw"].flatten().numpy()
k = int(cfg.shaping.n_samples)
adv = 0
for run in runs:
    p = load_policy(run)
    with torch.no_grad():
        adv = adv + (p.q(obs, act) - soft_value_of(p, k).value(obs)).flatten().numpy()
ship = load_policy("data/drum/policy")
with torch.no_grad():
    a_ship = (ship.q(obs, act) - soft_value_of(ship, k).value(obs)).flatten().numpy()
def c(x, y): return np.corrcoef(x, y)[0, 1]
print(f"n {len(r)} raw mean {r.mean():.2f} std {r.std():.2f} | value-shaped mean {rv.mean():.2f} std {rv.std():.2f}")
print(f"sum A_i mean {adv.mean():.2f} std {adv.std():.2f} corr(sumA, value-shaped) {c(adv, rv):.2f} corr(sumA, raw) {c(adv, r):.2f}")
print(f"shipped A mean {a_ship.mean():.2f} std {a_ship.std():.2f} corr(A*, raw) {c(a_ship, r):.2f} corr(A*, sumA) {c(a_ship, adv):.2f}")
