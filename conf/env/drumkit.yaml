# Simulated Barrett WAM with a drumstick and a two-pad kit (thesis Ch. 6), played through its position servos.
# python train.py experiment=drum_trajopt score=<file.mid> [env.count_in_s=1.5] [env.skills=<skills.pt>]
# Every key's default and comment: DrumEnvConfig (blend_rl/drum/config.py; the env's own options on DrumKitConfig).
defaults:
  - /schema/env@_here_: drumkit
  - _self_

subrewards:                  # the kit's split by pad (the schema's is empty: YAML mappings merge into it)
  snare: {promp_snare: 1.0, hit_snare: 1.0, wrong_snare: 1.0, vaj: 0.5}   # play the snare's notes (half the vaj)
  tom: {promp_tom: 1.0, hit_tom: 1.0, wrong_tom: 1.0, vaj: 0.5}           # play the tom's notes (half the vaj)
