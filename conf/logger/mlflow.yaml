# TensorBoard event files plus an MLflow run (needs the mlflow extra: pip install -e ".[mlflow]").
# By default a file store in the run folder: mlflow ui --backend-store-uri <run>/mlruns
defaults:
  - /schema/logger@_here_: logger
  - _self_

backends: [tensorboard, mlflow] # scalar sinks: any of tensorboard, csv, wandb, mlflow
flush_secs: 10               # seconds between TensorBoard flushes
mlflow:
  tracking_uri: null         # null = file store <run>/mlruns/; or sqlite:///mlflow.db, http://host:5000, ...
  experiment: blend_rl       # MLflow experiment the run goes into (created when missing)
  name: null                 # MLflow run name (null = the run folder's name)
