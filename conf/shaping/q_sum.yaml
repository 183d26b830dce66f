# Baseline: zero-shot policy from sum_i Q_i (Haarnoja et al. 2018), no further learning.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [q_sum]               # the mode (registry: blend_rl/shaping/modes.py)
