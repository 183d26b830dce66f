# Deterministic Taxi-v4 with a wall-collision penalty (thesis Ch. 5).
defaults:
  - /schema/env@_here_: taxi
  - _self_

subrewards:                  # sub-reward name -> {reward term: weight}; the groups must sum to the full reward
  walls: {wall: 1.0}                               # "avoid walls": 0 or wall_penalty
  task: {move: 1.0, dropoff: 1.0, illegal: 1.0}    # "deliver": Taxi-v4's own reward (-1 / +20 / -10)
