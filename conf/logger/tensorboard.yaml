# TensorBoard event files in the run folder (tensorboard --logdir outputs).
defaults:
  - /schema/logger@_here_: logger
  - _self_
