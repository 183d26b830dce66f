# Periodic checkpoints of the whole training state in <run>/checkpoints/ (resume=<run> continues from the latest).
defaults:
  - /schema/checkpoint@_here_: checkpoint
  - _self_
