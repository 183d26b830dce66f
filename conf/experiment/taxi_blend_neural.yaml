# @package _global_
# Taxi blending with neural soft Q-learning: sub-policies "walls" and "task", then the composite under every mode.
# python train.py experiment=taxi_blend_neural [seed=N]     (sweep: python train.py -m experiment=... seed=0,1,2)
defaults:
  - /collector: single       # one env in the training process (conf/collector/)
  - /checkpoint: default     # periodic checkpoints in each nested run (conf/checkpoint/)
  - override /env: taxi_onehot
  - override /algo: soft_q
  - override /shaping: all

runner: neural_blend         # blend_rl/experiments/neural_blend.py
shaping:
  modes: [none, value, value_corrected, log_policy, q_init, q_sum, max_q]  # composite learners (advantage, gpi and gpi_init too)
