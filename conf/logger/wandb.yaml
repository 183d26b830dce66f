# TensorBoard event files plus a Weights & Biases run (needs the wandb extra: pip install -e ".[wandb]").
# Offline by default: the run's files stay in <run>/wandb/ (upload later: wandb sync <run>/wandb/offline-run-*);
# python train.py ... logger=wandb logger.wandb.project=NAME logs online (after `wandb login`).
defaults:
  - /schema/logger@_here_: logger
  - _self_

backends: [tensorboard, wandb] # scalar sinks: any of tensorboard, csv, wandb, mlflow
