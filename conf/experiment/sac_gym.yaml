# @package _global_
# Neural maximum-entropy RL on a gymnasium env: SAC on HalfCheetah-v5 by default, one off-policy TorchRL loop.
# python train.py experiment=sac_gym [env=pusher] [env.subreward=reach] [algo.learn_alpha=true] [seed=N]
# python train.py experiment=sac_gym algo=soft_q env=taxi_onehot        (neural soft Q-learning, discrete actions)
# python train.py experiment=sac_gym resume=outputs/2026-12-13/16-35-36 (continue a run from its latest checkpoint)
defaults:
  - /collector: single       # one env in the training process (conf/collector/)
  - /checkpoint: default     # periodic checkpoints in <run>/checkpoints/ (conf/checkpoint/)
  - override /env: halfcheetah
  - override /algo: sac
  - override /shaping: none

runner: neural               # blend_rl/experiments/neural.py
