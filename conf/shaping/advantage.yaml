# Reward replaced by sum_i (Q_i(s,a) - V_i(s)): Eq. 4.4 through the sub-policies' critics (neural SAC only;
# for tabular soft-Q it is log_policy exactly). blend_rl/shaping/transform.py.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [advantage]           # the mode (registry: blend_rl/shaping/modes.py)
