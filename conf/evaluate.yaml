# Play a run's policy; the evaluation gets a folder of its own (the run's training-time files stay as they are).
# drumming (no run=: the shipped policy): python evaluate.py [run=<run folder>] score=<file.mid> [video=true] [out=<dir>]
# gymnasium runs (Pusher, HalfCheetah, Taxi one-hot): python evaluate.py run=<neural run> [episodes=20] [video=true]
defaults:
  - evaluate_schema          # structured schema (blend_rl/drum/config.py): typed keys, unknown keys rejected
  - _self_
  - override hydra/job_logging: stdout   # log to the terminal only: evaluate writes nothing into the cwd

run: null                    # a drum_trajopt run folder, a policy run (experiment=drum_sac, or a nested run of a blend
                             # experiment), or any neural run (experiment=sac_gym: Pusher, HalfCheetah, Taxi one-hot);
                             # null = the drumming policy shipped in data/drum/policy
policy: final                # policy runs: final (policy.pt) or best (policy_best.pt: the best validation F1 so far)
score: null                  # drumming: .mid / .json path or inline notes. Trajectory runs: null = the run's own score;
                             # its stored trajectory is played for that very score, any other is re-optimised with the
                             # run's settings. Policy runs: any score (null = validation score 0), played as it is read
drop_unknown: null           # drumming: drop score notes on pads the kit lacks instead of refusing the score
                             # (null = the run's own env.drop_unknown)
episodes: 10                 # gymnasium runs: deterministic episodes played (mean return, std, bootstrap 95 % CI)
out: null                    # where the files go; null = <run>/evaluate/<score or env>_<seed>/
                             # (outputs/evaluate/<score>_<seed>/ for the shipped policy); never the run folder itself
video: false                 # also write performance.mp4 (drumming: with synthesized drum audio; MuJoCo, headless EGL)
video_fps: 25                # drumming video frame rate (frames are the simulated state at those times); gymnasium
                             # videos hold every env step and play at the env's own render_fps
video_width: 480             # video frame width [px] (even)
video_height: 360            # video frame height [px] (even)
camera: player               # drumming: player (behind, above the arm: every pad apart) or side (the robot's right)
audio_rate: 22050            # audio sample rate of the drumming video's sound track [Hz]
window_s: 0.05               # drumming: onset matching window (+-) for F1 and the timing statistics [s]
seed: 0                      # drumming policies: the start posture (env.init_noise); gymnasium runs: the env seed
                             # of the first episode; the same seed, the same evaluation
threads: 1                   # torch intra-op threads
progress: true               # print progress lines

hydra:
  run:
    dir: .                   # no Hydra output folder: the evaluation folder gets the files
  output_subdir: null        # do not write .hydra/ anywhere (the run folder keeps its training config)
  job:
    chdir: false             # paths stay relative to the launch directory
