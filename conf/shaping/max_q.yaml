# Baseline: zero-shot, act on max_i Q_i, each sub-policy's value on its OWN sub-reward (not GPI: the values are on
# different rewards; the rule blend_rl called gpi before).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [max_q]               # the mode (registry: blend_rl/shaping/modes.py)
