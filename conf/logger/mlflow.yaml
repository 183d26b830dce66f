# TensorBoard event files plus an MLflow run (needs the mlflow extra: pip install -e ".[mlflow]").
# By default a file store in the run folder: mlflow ui --backend-store-uri <run>/mlruns
defaults:
  - /schema/logger@_here_: logger
  - _self_

backends: [tensorboard, mlflow] # scalar sinks: any of tensorboard, csv, wandb, mlflow
