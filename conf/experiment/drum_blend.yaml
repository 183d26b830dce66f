# @package _global_
# Blending per-drum subskills (thesis Ch. 6 + Ch. 4): one SAC sub-policy per pad, trained on that pad's reward
# terms only (conf/env/drumkit.yaml env.subrewards), then the full-kit policy learned under every mode through
# ValueShaping, from scratch (none) and zero-shot (q_sum); the same settings as experiment=drum_sac otherwise.
# Sub-policies imitate the two-pad demonstrations unless algo.subpolicy_demos names per-pad ones (README).
# python train.py -m experiment=drum_blend seed=0,1,2,3,4      then   python -m blend_rl.report multirun/<date>/<time>
defaults:
  - drum_sac                 # env, algo, collector and checkpoint settings of the single drumming policy
  - override /shaping: all

runner: neural_blend         # blend_rl/experiments/neural_blend.py (nested runs, resumable)
shaping:
  modes: [none, value, value_corrected, log_policy, q_sum]  # composite learners; gpi, advantage, q_init too
