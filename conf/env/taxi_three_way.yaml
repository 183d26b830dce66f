# Taxi with the task reward split three ways (an example of a user-defined split: any number of groups).
defaults:
  - /schema/env@_here_: taxi
  - _self_

name: taxi_three_way         # label of this env in metrics.json and reports
kind: taxi                   # which env builder to use
rainy_probability: 1.0       # probability a move goes as intended (< 1: Taxi-v4 is_rainy slips)
wall_penalty: -100.0         # reward added when a move leaves the taxi where it was
time_limit: 200              # episode step limit (truncation, bootstrapped)
subrewards:                  # sub-reward name -> {reward term: weight}; must sum to the full reward
  walls: {wall: 1.0}                 # avoid walls
  deliver: {move: 1.0, dropoff: 1.0} # reach the goal quickly
  legal: {illegal: 1.0}              # never pick up / drop off illegally
