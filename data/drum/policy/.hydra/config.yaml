env:
  name: drumkit
  kind: drumkit
  dof: 7
  pads: null
  control_hz: 50.0
  max_delta: 0.2
  count_in_s: 1.0
  tail_s: 0.5
  skills: data/drum/skills.pt
  note_map: null
  drop_unknown: false
  min_gap_s: 0.25
  refractory_s: 0.03
  speed_range:
  - 0.3
  - 3.0
  vaj_alpha: 1000000000.0
  hit_tolerance_s: 0.1
  render_width: 320
  render_height: 240
  shadow_size: 512
  camera: side
  action_mode: absolute
  action_range: 0.5
  n_upcoming: 4
  horizon_s: 2.0
  recent_note: true
  obs_scaling: true
  reward_weights:
    promp: 0.001
    vaj: 0.001
    hit: 10.0
    wrong: 10.0
  promp_floor: null
  hit_sigma_s: 0.02
  velocity_sigma: null
  wrong_pad_penalty: 1.0
  extra_hit_penalty: 1.0
  miss_penalty: 1.0
  init_noise: 0.01
  random_duration_s: 8.0
  random_bpm_range:
  - 60.0
  - 140.0
  random_velocity_range:
  - 40
  - 127
  random_grid:
  - 1
  - 2
  - 3
  - 4
  random_off_grid_prob: 0.15
  random_sustain_prob: 0.3
  random_pads: null
  subrewards:
    snare:
      promp_snare: 1.0
      hit_snare: 1.0
      wrong_snare: 1.0
      vaj: 0.5
    tom:
      promp_tom: 1.0
      hit_tom: 1.0
      wrong_tom: 1.0
      vaj: 0.5
  subreward: null
  eval_video_s: 4.0
  eval_window_s: 0.05
algo:
  name: sac
  alpha: 0.01
  gamma: 0.99
  frames: 100000
  subpolicy_frames: null
  subpolicy_demos: null
  init_random_frames: 0
  batch_size: 256
  buffer_size: 1000000
  utd_ratio: 1.0
  tau: 0.005
  hidden:
  - 256
  - 256
  activation: relu
  loss_function: l2
  grad_clip: null
  prioritized: false
  eval_every: 10000
  eval_episodes: 8
  log_every: 1000
  demos: data/drum/planner_demos.npz
  demo_limit: null
  demo_ratio: 0.25
  pretrain_updates: 80000
  pretrain_log_every: 1000
  bc_weight: 1.0
  learn_alpha: false
  target_entropy: null
  min_alpha: null
  num_qvalue_nets: 2
  critic_layer_norm: true
  actor_lr: 0.0003
  critic_lr: 0.0003
  alpha_lr: 0.0003
shaping:
  modes:
  - none
  subpolicies: null
  zero_reward: null
  where: env
  n_samples: 4
logger:
  backends:
  - tensorboard
  flush_secs: 10
experiment_name: neural
seed: 4
device: cpu
threads: 1
progress: true
collector:
  num_workers: 1
  frames_per_batch: 50
  backend: local
  launcher: mp
  tcp_port: null
  slurm: {}
checkpoint:
  every: 10000
  pretrain_every: 5000
  keep: 3
  save_buffer: false
resume: null
score: null
