# Deterministic Taxi-v4 with a wall-collision penalty (thesis Ch. 5).
defaults:
  - /schema/env@_here_: taxi
  - _self_

name: taxi                   # label of this env in metrics.json and reports
kind: taxi                   # which env builder to use (only taxi for the tabular experiments)
rainy_probability: 1.0       # probability a move goes as intended; < 1 turns on Taxi-v4 is_rainy (lateral slips)
wall_penalty: -100.0         # reward added when a move leaves the taxi where it was (wall or grid edge)
time_limit: 200              # episode step limit: truncation, bootstrapped by learners, not a terminal state
subrewards:                  # sub-reward name -> {reward term: weight}; the groups must sum to the full reward
  walls: {wall: 1.0}                               # "avoid walls": 0 or wall_penalty
  task: {move: 1.0, dropoff: 1.0, illegal: 1.0}    # "deliver": Taxi-v4's own reward (-1 / +20 / -10)
