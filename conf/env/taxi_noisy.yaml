# Taxi with 10 % transition noise: a move goes as intended with probability 0.9, else sideways.
defaults:
  - taxi
  - _self_

name: taxi_noisy             # label of this env in metrics.json and reports
rainy_probability: 0.9       # probability a move goes as intended (each lateral direction gets half the rest)
