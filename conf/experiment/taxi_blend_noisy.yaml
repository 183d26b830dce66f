# @package _global_
# Taxi blending with 10 % transition noise (thesis Fig. 5.3, bottom). Model-free learning needs far more samples
# here: a single unlucky -100 slip can make a near-greedy learner abandon an action for a long time.
# python train.py experiment=taxi_blend_noisy [seed=N]    (exact version: python train.py algo=soft_vi env=taxi_noisy)
defaults:
  - override /env: taxi_noisy
  - override /algo: tabular_soft_q
  - override /shaping: all

runner: taxi_blend           # blend_rl/experiments/taxi_blend.py
algo:
  steps: 2000000             # composite env steps per learner
  subpolicy_steps: 2000000   # sub-policy env steps (each)
  eval_every: 5000           # env steps between exact evaluations
