# Baseline: learn on the env reward, warm-started from Q = max_i Q^{pi_i}_r (the GPI task values: every sub-policy
# evaluated on the task reward, as shaping=gpi does). Tabular: the table starts at the exact / learned evaluations.
# Neural: the successor critics are fitted first (the gpi_* keys; their frames are the mode's cost, metrics.json
# gpi_init), then the learner's critic is a residual over them as in q_init (blend_rl/neural/gpi.py make_gpi_prior).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [gpi_init]            # the mode (registry: blend_rl/shaping/modes.py)
