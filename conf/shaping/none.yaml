# Learn from scratch on the env reward (no sub-policies used).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [none]                # composition mode(s) to run; see blend_rl/shaping/potentials.py
subpolicies: null            # run folder to load sub-policies from (its subpolicies.pt); null = train them here
