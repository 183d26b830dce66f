# Zero-shot generalised policy improvement (Barreto et al. 2017; max-ent: Hunt et al. 2019): act on max_i Q^{pi_i}_r,
# every sub-policy evaluated on the task reward (sum of its values on each sub-reward, entropy once).
# Tabular: exact evaluations (soft VI) or tables learned beside the sub-policies (soft Q). Neural: per sub-policy one
# critic per sub-reward and one for its entropy term, fitted off-policy on frames the sub-policies collect
# (blend_rl/neural/gpi.py); python train.py experiment=sac_gym env=pusher shaping=gpi shaping.subpolicies=[a,b]
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [gpi]                 # the mode (registry: blend_rl/shaping/modes.py)
