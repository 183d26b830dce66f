# Like value, with Phi = sum_i V_i - (n-1) V_0: removes the n-fold entropy bonus.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [value_corrected]     # the mode (registry: blend_rl/shaping/modes.py)
