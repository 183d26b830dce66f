# Model-free tabular soft Q-learning with Boltzmann exploration; many learners step at once in numpy.
defaults:
  - /schema/algo@_here_: tabular_soft_q
  - _self_
