# Remote env workers as Ray actors (TorchRL RayCollector; needs the cluster extra). The learner stays in this
# process; each worker steps its own env with a copy of the policy, refreshed after every batch.
# python train.py experiment=sac_gym collector=ray collector.num_workers=4 [collector.ray.address=auto]
defaults:
  - /schema/collector@_here_: collector
  - _self_

backend: ray                 # local (conf/collector/single|multi_sync) | distributed | ray (this file)
num_workers: 2               # remote collectors (one env and one CPU each), seeded seed + i
frames_per_batch: 100        # frames per batch over all workers together (a multiple of num_workers)
