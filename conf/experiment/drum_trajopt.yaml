# @package _global_
# Robot drumming by trajectory optimisation (thesis Ch. 6): optimise the joint trajectory for a whole score on the
# ProMP log-density reward minus the velocity/acceleration/jerk penalty, play it in MuJoCo, re-time, evaluate.
# python train.py experiment=drum_trajopt score=data/scores/alternate_quarters_100bpm.mid
# python evaluate.py run=<run folder> score=<file.mid> [video=true]
defaults:
  - override /env: drumkit
  - override /algo: trajopt
  - override /shaping: none

experiment_name: drum_trajopt  # runner: blend_rl/experiments/drum_trajopt.py
env:
  max_delta: 0.5             # the plan is played at this rate bound [rad per step]: large, no planned target clipped
score: null                  # the score to play: .mid / .json path (relative to the cwd) or inline [[time_s, pad, velocity], ...]
