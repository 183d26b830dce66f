# Several env worker processes stepped in lockstep (TorchRL MultiSyncCollector); weights synced after each batch.
defaults:
  - /schema/collector@_here_: collector
  - _self_

num_workers: 2               # env worker processes; > 1 uses TorchRL MultiSyncCollector (not bitwise reproducible)
frames_per_batch: 100        # frames collected between two rounds of updates, over all workers together
