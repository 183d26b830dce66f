# MuJoCo Pusher-v5 (gymnasium 1.4): push the object to the goal; reward = reward_near + reward_dist + reward_ctrl.
# python train.py experiment=sac_gym env=pusher [env.subreward=reach]
defaults:
  - /schema/env@_here_: gym
  - _self_

name: pusher                 # label of this env in metrics.json and reports
id: Pusher-v5                # gymnasium env id
terms: [reward_near, reward_dist, reward_ctrl]   # info keys that are reward terms; they sum to the env reward
subrewards:                  # sub-reward name -> {reward term: weight}; each term's weights add up to 1
  reach: {reward_near: 1.0, reward_ctrl: 0.5}    # bring the fingertip to the object (half the control cost)
  push: {reward_dist: 1.0, reward_ctrl: 0.5}     # bring the object to the goal (half the control cost)
