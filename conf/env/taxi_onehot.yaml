# Taxi-v4 with the wall penalty (as env=taxi), observed as a one-hot vector of its 500 states: neural soft-Q.
# python train.py experiment=sac_gym algo=soft_q env=taxi_onehot [env.subreward=walls]
defaults:
  - /schema/env@_here_: taxi_onehot
  - _self_

subrewards:                  # sub-reward name -> {reward term: weight}; the groups must sum to the full reward
  walls: {wall: 1.0}                               # "avoid walls": 0 or wall_penalty
  task: {move: 1.0, dropoff: 1.0, illegal: 1.0}    # "deliver": Taxi-v4's own reward (-1 / +20 / -10)
