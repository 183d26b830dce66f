# Potential-based shaping r + gamma*Phi(s') - Phi(s), Phi = sum_i V_i (thesis Eq. 4.5).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [value]               # composition mode(s) to run; see blend_rl/shaping/potentials.py
