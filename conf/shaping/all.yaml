# Every composition mode, learned side by side with the same seed (the taxi_blend comparison).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [none, value, value_corrected, log_policy, q_init, gpi_init, q_sum, max_q, gpi] # registry: blend_rl/shaping/modes.py
