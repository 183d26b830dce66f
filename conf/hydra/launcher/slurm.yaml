# Slurm cluster sweeps through submitit: python train.py -m hydra/launcher=slurm seed=0,1,2 hydra.launcher.partition=X
# (needs the cluster extra: pip install -e ".[cluster]")
defaults:
  - submitit_slurm

timeout_min: 240             # wall-clock limit of each job (minutes)
cpus_per_task: 2             # cores per job; torch uses cfg.threads of them
mem_gb: 8                    # memory per job (GB)
tasks_per_node: 1            # one training process per job
partition: null              # Slurm partition (cluster-specific; set it on the command line)
signal_delay_s: 120          # Slurm sends USR1 this long before the time limit (submitit requeues on it)
max_num_timeout: 0           # requeues on timeout; raise it for runs that resume from checkpoints
array_parallelism: 64        # at most this many jobs of a sweep run at once
