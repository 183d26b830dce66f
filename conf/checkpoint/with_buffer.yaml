# Checkpoints that include the replay buffer, so a resumed run continues exactly where it stopped.
defaults:
  - /schema/checkpoint@_here_: checkpoint
  - _self_

every: 10000                 # frames between checkpoints (0 = only at the end and on SIGTERM)
pretrain_every: 5000         # demonstration pre-training updates between checkpoints (0 = none until the first frames)
keep: 2                      # newest checkpoints kept; older ones are deleted after each new one is complete
save_buffer: true            # also save the replay buffer (exact resume; ~200 B per stored frame on MuJoCo)
