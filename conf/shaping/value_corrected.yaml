# Like value, with Phi = sum_i V_i - (n-1) V_0: removes the n-fold entropy bonus.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [value_corrected]     # composition mode(s) to run; see blend_rl/shaping/potentials.py
