# @package _global_
# The score-conditioned drumming policy (thesis Ch. 6 with RL): SAC on DrumKit-v0, trained on a new random score
# every episode against the ProMP log-density reward (+ vaj, hit and wrong terms); evaluated on fixed validation
# scores (onset F1, timing error) and shown in a short TensorBoard video at every evaluation.
# python train.py experiment=drum_sac [seed=N] [algo.frames=...]
# python evaluate.py run=<run folder> score=<file.mid> [video=true]
defaults:
  - /collector: single       # one env in the training process (conf/collector/)
  - /checkpoint: default     # periodic checkpoints in <run>/checkpoints/ (conf/checkpoint/)
  - override /env: drumkit
  - override /algo: sac
  - override /shaping: none

runner: neural               # blend_rl/experiments/neural.py (the drum evaluation is chosen by env.kind)
env:
  control_hz: 50.0           # 20 ms decisions: half the frames of 100 Hz per second of music (hits are timed at 1 ms)
  action_mode: absolute      # the action is a posture (ready +- action_range), reached at <= max_delta per step
  action_range: 0.5          # the demonstrated strokes stay within 0.4 rad of the ready posture on every joint
  max_delta: 0.2             # largest target change per 20 ms step [rad] (10 rad/s; loud strokes reach ~8 rad/s)
  obs_scaling: true          # O(1) arm features (behaviour cloning learns far faster with them: RESULTS.md,
                             # "How the recipe was found")
  recent_note: true          # also see the note just played (its follow-through is then Markov)
  reward_weights: {promp: 1.0e-3, vaj: 1.0e-3, hit: 10.0, wrong: 10.0}  # log-densities span -1e4..+20 per step:
                             # scaled so that rest costs ~-0.3 per step and a clean stroke earns 10 per credited note
  random_sustain_prob: 0.3   # 30 % of training (and validation) scores hold one dense pattern end to end: phrases
                             # alone left long alternations rare (RESULTS.md: alternating triplets)
algo:
  alpha: 0.01                # fixed temperature: on this reward scale (rest ~-0.3 per step) entropy must not
                             # dominate (a learned one drove the arm into noise: RESULTS.md)
  init_random_frames: 0      # no uniform random actions: the pre-trained actor explores from the start
  demos: data/drum/planner_demos.npz  # trajectory-optimiser performances of 192 random scores, 64 of them
                             # sustained patterns (python -m blend_rl.drum.planner_demonstrations; data/drum/README.md);
                             # null = learn from scratch (RESULTS.md: far slower)
  pretrain_updates: 80000    # critic loss + behaviour cloning on the demonstrations before the first frame
                             # (~15 min; validation F1 by update count: RESULTS.md)
  bc_weight: 1.0             # keep behaviour cloning on the demonstration rows online (loss_bc)
  critic_layer_norm: true    # without it the critic, pre-trained on demonstrations only, over-estimated the actor's
                             # first moves and online learning collapsed (RESULTS.md)
  eval_episodes: 8           # validation scores played per evaluation (fixed set, see blend_rl/drum/policy.py;
                             # policy_best.pt is chosen on them, so fewer make that choice noisy: RESULTS.md)
