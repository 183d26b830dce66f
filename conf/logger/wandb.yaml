# TensorBoard event files plus a Weights & Biases run (needs the wandb extra: pip install -e ".[wandb]").
# Offline by default: the run's files stay in <run>/wandb/ (upload later: wandb sync <run>/wandb/offline-run-*);
# python train.py ... logger=wandb logger.wandb.project=NAME logs online (after `wandb login`).
defaults:
  - /schema/logger@_here_: logger
  - _self_

backends: [tensorboard, wandb] # scalar sinks: any of tensorboard, csv, wandb, mlflow
flush_secs: 10               # seconds between TensorBoard flushes
wandb:
  project: null              # W&B project; null = offline (nothing leaves the machine), set = online
  entity: null               # W&B team or user (null = the logged-in user's default)
  group: null                # W&B run group, e.g. one per sweep (null = none)
  name: null                 # W&B run name (null = the run folder's name)
  tags: []                   # W&B run tags
  mode: null                 # online | offline | disabled; null = WANDB_MODE if set, else online iff project is set
