# Checkpoints that include the replay buffer: a resumed run learns on from the same data at once (the envs start new
# episodes, so it is not bit-identical to an uninterrupted run; README, "Faults and resuming").
defaults:
  - /schema/checkpoint@_here_: checkpoint
  - _self_

keep: 2                      # newest checkpoints kept; older ones are deleted after each new one is complete
save_buffer: true            # also save the replay buffer (no empty-buffer restart; ~200 B per stored frame on MuJoCo)
