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
max_delta: 0.5               # largest joint-target change per control step [rad]; large so no planned target is clipped
count_in_s: 1.0              # lead time before the score's first beat (score time 0) to get into position [s]
tail_s: 0.5                  # the performance goes on this long after the last onset [s]
skills: data/drum/skills.pt  # stroke ProMPs (python -m blend_rl.drum.fit_skills); relative: cwd, else the repository
note_map: null               # MIDI note map {pad: [note numbers]}; null = General MIDI (snare 37/38/40, toms 41-50)
drop_unknown: false          # drop score notes on pads the kit lacks instead of refusing the score
min_gap_s: 0.25              # scores with onsets closer than this (any pads) are refused: the fastest re-strike [s]
refractory_s: 0.03           # hit detector: contact-free time on a pad before a new onset counts [s]
speed_range: [0.3, 4.0]      # impact speeds [m/s] mapped to MIDI velocity 1 and 127 (linear in between)
vaj_alpha: 1.0e9             # env reward's Eq. 6.2 alpha (reported as eval/env/vaj; the optimiser uses algo.vaj_alpha)
hit_tolerance_s: 0.1         # env reward: a hit this close to a note's onset can be credited to it [s]
render_width: 320            # video frame width [px]
render_height: 240           # video frame height [px]
shadow_size: 512             # shadow map size (<= 1024 keeps headless EGL/OSMesa rendering fast)
camera: side                 # model camera the video is rendered from
