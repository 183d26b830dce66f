# Periodic checkpoints of the whole training state in <run>/checkpoints/ (resume=<run> continues from the latest).
defaults:
  - /schema/checkpoint@_here_: checkpoint
  - _self_

every: 10000                 # frames between checkpoints (0 = only at the end and on SIGTERM)
pretrain_every: 5000         # demonstration pre-training updates between checkpoints (0 = none until the first frames)
keep: 3                      # newest checkpoints kept; older ones are deleted after each new one is complete
save_buffer: false           # also save the replay buffer (no empty-buffer restart; ~200 B per stored frame on MuJoCo)
