# Exact soft value iteration on the env's model (model-based; vectorised over states, modes and sub-policies).
defaults:
  - /schema/algo@_here_: soft_vi
  - _self_
