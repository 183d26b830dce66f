# Sweeps on a Ray instance that this process starts on this machine (one job per Ray task; needs the cluster extra):
#   python train.py -m hydra/launcher=ray_local seed=0,1,2 experiment=sac_gym
# Run folders land under hydra.sweep.dir on this machine, as with the basic and joblib launchers.
defaults:
  - ray

ray:
  init:
    address: null            # null = start a local Ray instance in this process (it stops when the sweep ends)
    num_cpus: null           # CPUs Ray may schedule on: null = all of this machine's (Ray counts them itself)
    num_gpus: null           # GPUs Ray may schedule on: null = those Ray finds on this machine
    include_dashboard: false # no web dashboard for a local sweep (one process less; set true to watch jobs)
    object_store_memory: 100000000  # bytes of shared object store; jobs pass only configs and metrics through it
  remote:
    num_cpus: 1              # CPUs reserved per job (= the concurrency limit: num_cpus / this); keep threads=1
    num_gpus: 0              # GPUs reserved per job (set 1 with device=cuda: Ray sets CUDA_VISIBLE_DEVICES per job)
    max_retries: 0           # Ray must not rerun a crashed job into its own folder: relaunch it with resume=<run>
