# Model-free tabular soft Q-learning with Boltzmann exploration; many learners step at once in numpy.
defaults:
  - /schema/algo@_here_: tabular_soft_q
  - _self_

name: tabular_soft_q         # algorithm label in metrics.json
alpha: 0.1                   # entropy temperature of the soft Bellman target alpha * logsumexp(Q / alpha)
gamma: 0.99                  # discount factor (also used in the potential difference)
steps: 150000                # env steps for each composite learner (x-axis of its learning curve)
subpolicy_steps: 300000      # env steps for each sub-policy (reported separately, never in the composite's count)
lr: 1.0                      # learning rate (initial rate for the linear and visit schedules)
lr_schedule: visit           # constant | linear (to lr_min over `steps`) | visit (lr / n(s,a)^lr_power)
lr_power: 0.5                # exponent of the visit-count schedule (0.5 was best for `none` of 0.5/0.7/1)
lr_min: 0.0                  # floor of the decaying schedules
explore_temperature: null    # Boltzmann temperature of the behaviour policy; null = alpha (MaxEnt-consistent)
eval_every: 1000             # env steps between exact evaluations of the greedy policy (curve resolution)
subpolicy_start: env          # where sub-policy training episodes start: env (Taxi's own starts) or uniform (every
                             # non-terminal state equally likely: coverage); the composite always starts as the env does
