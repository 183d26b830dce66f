# Trajectory optimisation on the ProMP reward (thesis Eqs. 6.1-6.3) with torch autograd, then play + re-time.
# See blend_rl/drum/trajopt/ for the objective, the joint-target law and the timing compensation; every key's
# default and comment: TrajOptConfig (blend_rl/drum/config.py).
defaults:
  - /schema/algo@_here_: trajopt
  - _self_
