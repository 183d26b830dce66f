# Neural soft Q-learning (blend_rl SoftQLoss) on a discrete-action env, Boltzmann exploration.
defaults:
  - /schema/algo@_here_: soft_q
  - _self_
