# Sweeps on a running Ray cluster (started beforehand with `ray start --head` / `ray up cluster.yaml`; needs the
# cluster extra on every node):
#   python train.py -m hydra/launcher=ray_cluster hydra.sweep.dir=/shared/blend_rl/sweeps/A seed=0,1,2 ...
# Each job writes its run folder on the node that runs it: hydra.sweep.dir must be on a filesystem that every node
# mounts at the same path (NFS, Lustre, ...), or the run folders stay scattered over the nodes' local disks.
defaults:
  - ray

ray:
  init:
    address: auto            # join the cluster this node belongs to (RAY_ADDRESS or the head started by `ray start`)
    object_store_memory: null  # the cluster's own setting (must not be passed when joining a running cluster)
  remote:
    num_cpus: 1              # CPUs reserved per job on whichever node runs it; keep threads=1 (or raise both)
    num_gpus: 0              # GPUs reserved per job (1 with device=auto/cuda places jobs on GPU nodes)
    max_retries: 0           # a job on a lost node is not rerun into its own folder: relaunch it with resume=<run>
