# Reward replaced by alpha * sum_i log pi_i(a|s) (thesis Eq. 4.4).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [log_policy]          # composition mode(s) to run; see blend_rl/shaping/potentials.py
