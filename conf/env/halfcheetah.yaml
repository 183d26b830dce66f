# MuJoCo HalfCheetah-v5 (gymnasium 1.4): run forward; reward = reward_forward + reward_ctrl, both reported in info.
# python train.py experiment=sac_gym [env.subreward=forward]
defaults:
  - /schema/env@_here_: gym
  - _self_

name: halfcheetah            # label of this env in metrics.json and reports
kind: gym                    # env builder: gym (any gymnasium id whose info reports the reward terms)
id: HalfCheetah-v5           # gymnasium env id
time_limit: null             # episode step limit (truncation, bootstrapped); null = gymnasium's own (1000)
make_kwargs: {}              # extra gymnasium.make keyword arguments, e.g. {ctrl_cost_weight: 0.1}
terms: [reward_forward, reward_ctrl]   # info keys that are reward terms; they must sum to the env reward
subrewards:                  # sub-reward name -> {reward term: weight}; the groups must sum to the full reward
  forward: {reward_forward: 1.0}       # forward velocity
  ctrl: {reward_ctrl: 1.0}             # -0.1 * |action|^2
subreward: null              # train on this sub-reward instead (null = the full reward; zero = the zero reward)
