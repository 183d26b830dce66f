# MuJoCo HalfCheetah-v5 (gymnasium 1.4): run forward; reward = reward_forward + reward_ctrl, both reported in info.
# python train.py experiment=sac_gym [env.subreward=forward]
defaults:
  - /schema/env@_here_: gym
  - _self_

subrewards:                  # sub-reward name -> {reward term: weight}; the groups must sum to the full reward
  forward: {reward_forward: 1.0}       # forward velocity
  ctrl: {reward_ctrl: 1.0}             # -0.1 * |action|^2
