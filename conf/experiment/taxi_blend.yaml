# @package _global_
# Taxi subskill blending (thesis Ch. 5): sub-policies "walls" and "task", then the full task under every mode.
# python train.py experiment=taxi_blend [algo=soft_vi] [env=taxi_noisy] [seed=N]
defaults:
  - override /env: taxi
  - override /algo: tabular_soft_q
  - override /shaping: all

runner: taxi_blend           # blend_rl/experiments/taxi_blend.py
