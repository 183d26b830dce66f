# Checkpoints that include the replay buffer, so a resumed run continues exactly where it stopped.
defaults:
  - /schema/checkpoint@_here_: checkpoint
  - _self_

every: 10000                 # frames between checkpoints (0 = only at the end and on SIGTERM)
keep: 2                      # newest checkpoints kept; older ones are deleted after each new one is complete
save_buffer: true            # also save the replay buffer (exact resume; ~200 B per stored frame on MuJoCo)
