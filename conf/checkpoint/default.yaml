# Periodic checkpoints of the whole training state in <run>/checkpoints/ (resume=<run> continues from the latest).
defaults:
  - /schema/checkpoint@_here_: checkpoint
  - _self_

every: 10000                 # frames between checkpoints (0 = only at the end and on SIGTERM)
keep: 3                      # newest checkpoints kept; older ones are deleted after each new one is complete
save_buffer: false           # also save the replay buffer (exact resume; ~200 B per stored frame on MuJoCo)
