# TensorBoard event files plus a flat scalars.csv (tag,step,value) for scripts.
defaults:
  - /schema/logger@_here_: logger
  - _self_

backends: [tensorboard, csv] # scalar sinks: any of tensorboard (event files), csv (scalars.csv), wandb, mlflow
