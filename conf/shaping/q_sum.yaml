# Baseline: zero-shot policy from sum_i Q_i (Haarnoja et al. 2018), no further learning.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [q_sum]               # composition mode(s) to run; see blend_rl/shaping/potentials.py
