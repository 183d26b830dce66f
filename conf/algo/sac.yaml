# Soft actor-critic (TorchRL SACLoss, v2: twin Q-nets, no V-net) on a continuous-action env.
defaults:
  - /schema/algo@_here_: sac
  - _self_
