# Collector nodes joined over torch.distributed (TorchRL DistributedSyncCollector, gloo): local processes or Slurm
# jobs. The learner stays in this process; each node steps its own env and receives the policy after every batch.
defaults:
  - /schema/collector@_here_: collector
  - _self_

backend: distributed         # local (conf/collector/single|multi_sync) | distributed (this file)
num_workers: 2               # collector nodes (one env each), seeded seed + i
frames_per_batch: 100        # frames per batch over all nodes together (a multiple of num_workers)
