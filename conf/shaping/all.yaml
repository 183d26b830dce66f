# Every composition mode, learned side by side with the same seed (the taxi_blend comparison).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [none, value, value_corrected, log_policy, q_init, q_sum, gpi] # see blend_rl/shaping/potentials.py
subpolicies: null            # run folder to load sub-policies from (its subpolicies.pt); null = train them here
