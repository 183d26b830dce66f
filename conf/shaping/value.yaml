# Potential-based shaping r + gamma*Phi(s') - Phi(s), Phi = sum_i V_i (thesis Eq. 4.5).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [value]               # the mode (registry: blend_rl/shaping/modes.py)
