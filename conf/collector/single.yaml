# One env stepped in the training process (TorchRL Collector): deterministic, the default.
defaults:
  - /schema/collector@_here_: collector
  - _self_
