# Baseline: learn on the env reward, warm-started from Q = sum_i Q_i.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [q_init]              # the mode (registry: blend_rl/shaping/modes.py)
