env:
  name: pusher
  kind: gym
  id: Pusher-v5
  time_limit: null
  make_kwargs: {}
  terms:
  - reward_near
  - reward_dist
  - reward_ctrl
  subrewards:
    reach:
      reward_near: 1.0
      reward_ctrl: 0.5
    push:
      reward_dist: 1.0
      reward_ctrl: 0.5
  subreward: null
algo:
  name: sac
  alpha: 0.2
  gamma: 0.99
  frames: 20000
  subpolicy_frames: 30000
  subpolicy_demos: null
  init_random_frames: 2000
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
  eval_every: 1000
  eval_episodes: 5
  log_every: 1000
  demos: null
  demo_limit: null
  demo_ratio: 0.25
  pretrain_updates: 0
  pretrain_log_every: 1000
  bc_weight: 0.0
  compile: false
  compile_mode: null
  cudagraphs: false
  learn_alpha: false
  target_entropy: null
  min_alpha: null
  num_qvalue_nets: 2
  critic_layer_norm: false
  actor_lr: 0.0003
  critic_lr: 0.0003
  alpha_lr: 0.0003
shaping:
  modes:
  - value_corrected
  subpolicies:
  - docs/results/pusher/modes/stage1/subpolicies/reach
  - docs/results/pusher/modes/stage1/subpolicies/push
  subpolicies_from: null
  zero_reward: docs/results/pusher/modes/stage1/subpolicies/zero
  where: env
  n_samples: 4
  prior_fade: null
  entropy_correction: false
  weights: null
  scale_fade: null
  gpi_frames: 2000
  gpi_steps: 2000
  gpi_batch_size: 256
  gpi_hidden:
  - 64
  - 64
  gpi_lr: 0.001
  gpi_tau: 0.01
logger:
  backends:
  - tensorboard
  flush_secs: 10
  wandb:
    project: null
    entity: null
    group: null
    name: null
    tags: []
    mode: null
  mlflow:
    tracking_uri: null
    experiment: blend_rl
    name: null
runner: neural
seed: 9
device: cpu
threads: 1
progress: false
overwrite: false
collector:
  num_workers: 1
  frames_per_batch: 50
  backend: local
  launcher: mp
  tcp_port: null
  slurm: {}
  ray: {}
checkpoint:
  every: 10000
  pretrain_every: 5000
  keep: 3
  save_buffer: false
resume: null
score: null
