# Simulated Barrett WAM with a drumstick and a two-pad kit (thesis Ch. 6), played through its position servos.
# python train.py experiment=drum_trajopt score=<file.mid> [env.count_in_s=1.5] [env.skills=<skills.pt>]
defaults:
  - /schema/env@_here_: drumkit
  - _self_

name: drumkit                # label of this env in metrics.json and reports
kind: drumkit                # env builder: drumkit (blend_rl/DrumKit-v0, blend_rl/envs/drumkit/env.py)
dof: 7                       # arm version: 7 (full WAM) or 4 (no wrist)
pads: null                   # kit pads [{name, pos: [x, y, z], radius, thickness}, ...]; null = snare + tom default kit
control_hz: 100.0            # control rate [Hz]: joint targets are held for 1000 / control_hz physics steps of 1 ms
max_delta: 0.05              # largest joint-target change per control step [rad] (drum_trajopt: 0.5, drum_sac: 0.2)
count_in_s: 1.0              # lead time before the score's first beat (score time 0) to get into position [s]
tail_s: 0.5                  # the performance goes on this long after the last onset [s]
skills: data/drum/skills.pt  # stroke ProMPs (python -m blend_rl.drum.fit_skills); relative: cwd, else the repository
note_map: null               # MIDI note map {pad: [note numbers]}; null = General MIDI (snare 37/38/40, toms 41-50)
drop_unknown: false          # drop score notes on pads the kit lacks instead of refusing the score
min_gap_s: 0.25              # scores with onsets closer than this (any pads) are refused: the fastest re-strike [s]
refractory_s: 0.03           # hit detector: contact-free time on a pad before a new onset counts [s]
speed_range: [0.3, 3.0]      # impact speeds [m/s] mapped to MIDI velocity 1 and 127 (linear in between; 3 m/s:
                             # the fastest stroke the arm plays cleanly, see blend_rl/envs/drumkit/hits.py)
vaj_alpha: 1.0e9             # env reward's Eq. 6.2 alpha (reported as eval/env/vaj; the optimiser uses algo.vaj_alpha)
hit_tolerance_s: 0.1         # env reward: a hit this close to a note's onset can be credited to it [s]
render_width: 320            # video frame width [px]
render_height: 240           # video frame height [px]
shadow_size: 512             # shadow map size (<= 1024 keeps headless EGL/OSMesa rendering fast)
camera: side                 # model camera the video is rendered from
# --- the learned policy (experiment=drum_sac, drum_blend); trajectory optimisation ignores these ---
action_mode: delta           # delta: target += action * max_delta; absolute: action = posture in ready +- action_range
action_range: null           # absolute mode: half-width of the posture box around the ready posture [rad] (null: joint limits)
n_upcoming: 4                # K: upcoming notes in the observation (time until onset, pad one-hot, velocity / 127)
horizon_s: 2.0               # time-until-onset features are clipped to [0, horizon_s] [s]
obs_scaling: false           # arm features as (x - ready posture) / typical spread (0.5 rad, 5 rad/s, 0.3 m, 3 m/s)
recent_note: false           # also observe the last passed note (time since its onset, pad, velocity): the follow-through
reward_weights: {promp: 1.0, vaj: 1.0, hit: 10.0, wrong: 10.0}   # env reward = sum of weight * term (envs/drumkit/rewards.py)
promp_floor: null            # clip each pad's ProMP log-density below at this value (null: Eq. 6.1 unclipped)
hit_sigma_s: 0.02            # hit term exp(-(dt / hit_sigma_s)^2) of a credited hit [s]
velocity_sigma: null         # if set, the hit term also *= exp(-((v - v_note) / velocity_sigma)^2) (MIDI units)
wrong_pad_penalty: 1.0       # wrong term per uncredited hit while a note on another pad is open
extra_hit_penalty: 1.0       # wrong term per other uncredited hit
miss_penalty: 1.0            # wrong term per note whose tolerance window passed without a credited hit
init_noise: 0.01             # std of the Gaussian noise on the initial ready posture [rad]
random_duration_s: 8.0       # training scores (random each episode): onsets in [0, random_duration_s) [s]
random_bpm_range: [60.0, 140.0]   # training scores: tempo range [bpm]
random_velocity_range: [40, 127]  # training scores: MIDI velocity range
random_grid: [1, 2, 3, 4]    # training scores: subdivisions per beat to choose from (3 = triplets)
random_off_grid_prob: 0.15   # training scores: probability that an onset is moved off the grid
random_sustain_prob: 0.0     # training scores: probability that one pattern (alternation, doubles, runs of 3-4) is
                             # held for the whole score without rests
random_pads: null            # training scores: pads to use (null = every kit pad)
subrewards:                  # neural runs: sub-reward -> {pad reward term: weight}; each term's weights add up to 1
  snare: {promp_snare: 1.0, hit_snare: 1.0, wrong_snare: 1.0, vaj: 0.5}   # play the snare's notes (half the vaj)
  tom: {promp_tom: 1.0, hit_tom: 1.0, wrong_tom: 1.0, vaj: 0.5}           # play the tom's notes (half the vaj)
subreward: null              # train on this sub-reward instead (null = the full reward; zero = the zero reward)
eval_video_s: 4.0            # neural runs: seconds of the first validation score shown in TensorBoard's eval/video (0: none)
eval_window_s: 0.05          # neural runs: onset matching window (+-) of the validation F1 and timing figures [s]
