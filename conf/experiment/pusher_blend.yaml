# @package _global_
# Pusher-v5 blending with SAC: sub-policies "reach" (near + half the control cost) and "push" (distance + half the
# control cost), then the composite under every mode. Long: each nested run trains algo.frames frames.
# python train.py experiment=pusher_blend [seed=N] [algo.frames=...]
defaults:
  - /collector: single       # one env in the training process (conf/collector/)
  - /checkpoint: default     # periodic checkpoints in each nested run (conf/checkpoint/)
  - override /env: pusher
  - override /algo: sac
  - override /shaping: all

runner: neural_blend         # blend_rl/experiments/neural_blend.py
shaping:
  modes: [none, value, value_corrected, log_policy, q_init, q_sum, max_q]  # composite learners (advantage, gpi and gpi_init too)
