# TensorBoard event files in the run folder (tensorboard --logdir outputs).
defaults:
  - /schema/logger@_here_: logger
  - _self_

backends: [tensorboard]      # scalar sinks: tensorboard (event files) and/or csv (scalars.csv)
flush_secs: 10               # seconds between TensorBoard flushes
