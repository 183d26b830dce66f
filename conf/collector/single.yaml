# One env stepped in the training process (TorchRL Collector): deterministic, the default.
defaults:
  - /schema/collector@_here_: collector
  - _self_

num_workers: 1               # env worker processes; > 1 uses TorchRL MultiSyncCollector (not bitwise reproducible)
frames_per_batch: 50         # frames collected between two rounds of updates (and of checks for eval/checkpoint)
backend: local               # in this process (1 worker) or MultiSyncCollector worker processes; see distributed.yaml
