# Baseline: zero-shot generalised policy improvement, act on max_i Q_i (Barreto et al. 2017).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [gpi]                 # composition mode(s) to run; see blend_rl/shaping/potentials.py
subpolicies: null            # run folder to load sub-policies from (its subpolicies.pt); null = train them here
