# Learn from scratch on the env reward (no sub-policies used).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_
