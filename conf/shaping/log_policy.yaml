# Reward replaced by alpha * sum_i log pi_i(a|s) (thesis Eq. 4.4).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [log_policy]          # the mode (registry: blend_rl/shaping/modes.py)
