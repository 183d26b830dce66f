# Taxi-v4 with the wall penalty (as env=taxi), observed as a one-hot vector of its 500 states: neural soft-Q.
# python train.py experiment=sac_gym algo=soft_q env=taxi_onehot [env.subreward=walls]
defaults:
  - /schema/env@_here_: taxi_onehot
  - _self_

name: taxi_onehot            # label of this env in metrics.json and reports
kind: taxi_onehot            # env builder: Taxi through TorchRL, one-hot observation, integer actions
rainy_probability: 1.0       # probability a move goes as intended; < 1 turns on Taxi-v4 is_rainy (lateral slips)
wall_penalty: -100.0         # reward added when a move leaves the taxi where it was (wall or grid edge)
time_limit: 200              # episode step limit: truncation, bootstrapped by learners, not a terminal state
subrewards:                  # sub-reward name -> {reward term: weight}; the groups must sum to the full reward
  walls: {wall: 1.0}                               # "avoid walls": 0 or wall_penalty
  task: {move: 1.0, dropoff: 1.0, illegal: 1.0}    # "deliver": Taxi-v4's own reward (-1 / +20 / -10)
subreward: null              # train on this sub-reward instead (null = the full reward; zero = the zero reward)
