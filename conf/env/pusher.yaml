# MuJoCo Pusher-v5 (gymnasium 1.4): push the object to the goal; reward = reward_near + reward_dist + reward_ctrl.
# python train.py experiment=sac_gym env=pusher [env.subreward=reach]
defaults:
  - /schema/env@_here_: gym
  - _self_

name: pusher                 # label of this env in metrics.json and reports
kind: gym                    # env builder: gym (any gymnasium id whose info reports the reward terms)
id: Pusher-v5                # gymnasium env id
time_limit: null             # episode step limit (truncation, bootstrapped); null = gymnasium's own (100)
make_kwargs: {}              # extra gymnasium.make keyword arguments, e.g. {reward_near_weight: 0.5}
terms: [reward_near, reward_dist, reward_ctrl]   # info keys that are reward terms; they sum to the env reward
subrewards:                  # sub-reward name -> {reward term: weight}; each term's weights add up to 1
  reach: {reward_near: 1.0, reward_ctrl: 0.5}    # bring the fingertip to the object (half the control cost)
  push: {reward_dist: 1.0, reward_ctrl: 0.5}     # bring the object to the goal (half the control cost)
subreward: null              # train on this sub-reward instead (null = the full reward; zero = the zero reward)
