# Taxi with the task reward split three ways (an example of a user-defined split: any number of groups).
defaults:
  - /schema/env@_here_: taxi
  - _self_

name: taxi_three_way         # label of this env in metrics.json and reports
subrewards:                  # sub-reward name -> {reward term: weight}; must sum to the full reward
  walls: {wall: 1.0}                 # avoid walls
  deliver: {move: 1.0, dropoff: 1.0} # reach the goal quickly
  legal: {illegal: 1.0}              # never pick up / drop off illegally
