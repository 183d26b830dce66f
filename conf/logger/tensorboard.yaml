# TensorBoard event files in the run folder (tensorboard --logdir outputs).
defaults:
  - /schema/logger@_here_: logger
  - _self_

backends: [tensorboard]      # scalar sinks: any of tensorboard (event files), csv (scalars.csv), wandb, mlflow
flush_secs: 10               # seconds between TensorBoard flushes
