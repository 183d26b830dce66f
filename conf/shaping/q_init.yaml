# Baseline: learn on the env reward, warm-started from Q = sum_i Q_i.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [q_init]              # composition mode(s) to run; see blend_rl/shaping/potentials.py
