# Play a score with a drumming run (a trajectory run or a learned policy) and write hits.csv, eval.json,
# timeline.png (+ performance.mp4).
# python evaluate.py [run=<run folder>] score=<file.mid> [video=true] [out=<dir>]   (no run=: the shipped policy)
defaults:
  - evaluate_schema          # structured schema (blend_rl/drum/config.py): typed keys, unknown keys rejected
  - _self_
  - override hydra/job_logging: stdout   # log to the terminal only: evaluate writes nothing into the cwd

run: null                    # a drum_trajopt run folder or a policy run (experiment=drum_sac, or a drum_blend nested run);
                             # null = the policy shipped in data/drum/policy
policy: final                # policy runs: final (policy.pt) or best (policy_best.pt: the best validation F1 so far)
score: null                  # .mid / .json path or inline notes. Trajectory runs: null = the run's own score; its stored
                             # trajectory is played for that very score, any other is re-optimised with the run's settings.
                             # Policy runs: any score (null = validation score 0), played as it is read
out: null                    # where the files go; null = the run folder (outputs/evaluate/<score> for the shipped policy)
video: false                 # also render performance.mp4 (MuJoCo, headless EGL) with synthesized drum audio
video_fps: 25                # video frame rate (frames are the simulated state at those times)
audio_rate: 22050            # audio sample rate of the video's sound track [Hz]
window_s: 0.05               # onset matching window (+-) for F1 and the timing statistics [s]
seed: 0                      # policy runs: seeds the start-posture noise (env.init_noise), so a performance repeats
threads: 1                   # torch intra-op threads
progress: true               # print progress lines

hydra:
  run:
    dir: .                   # no Hydra output folder: the run folder (or out) gets the files
  output_subdir: null        # do not write .hydra/ anywhere (the run folder keeps its training config)
  job:
    chdir: false             # paths stay relative to the launch directory
