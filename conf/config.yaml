# blend_rl root config. Every run: python train.py [experiment=NAME] [group=option] [key=value ...]
defaults:
  - base_config              # structured schema (blend_rl/config.py): typed keys, unknown keys rejected
  - _self_                   # values below, then the groups and the experiment override them
  - env: taxi                # environment and its reward split into sub-rewards (conf/env/)
  - algo: tabular_soft_q     # learner for sub-policies and composite (conf/algo/)
  - shaping: all             # composition modes to learn/compare (conf/shaping/)
  - logger: tensorboard      # where scalars go (conf/logger/)
  - experiment: taxi_blend   # what to run (conf/experiment/); sets the groups above to a tested combination

experiment_name: taxi_blend  # which experiment runner blend_rl.run dispatches to (set by the experiment file)
seed: 0                      # master seed: same seed + same config = identical curves
device: cpu                  # torch device of networks, losses, replay storage, sub-policies, shaping: auto (cuda
                             # when present, else cpu) | cpu | cuda | cuda:N; envs step on the CPU; tabular: numpy
threads: 1                   # torch intra-op threads; keep 1 in sweeps (OpenMP collapses when jobs share cores)
progress: true               # show a tqdm progress bar on stderr
resume: null                 # a run folder to continue (its own saved config; only the budget may change)
overwrite: false             # a fresh run into a folder holding a run: true moves the old run to <folder>.old-<k>

hydra:
  callbacks:
    validate:                # blend_rl/validate.py: ranges, unknown keys, devices, files; before the run folder exists
      _target_: blend_rl.callbacks.ValidateCallback
    folder_check:            # a read-only or full disk: one line naming the folder before Hydra writes there
      _target_: blend_rl.callbacks.FolderCheck
  run:
    dir: outputs/${hydra.runtime.choices.experiment}/${env.name}/seed${seed}_${now:%Y-%m-%d}_${now:%H-%M-%S}  # one folder per run
  sweep:
    dir: multirun/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d}_${now:%H-%M-%S}  # one folder per sweep ...
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}       # ... and a subfolder per job
  # Hydra's config copy and log go to a staging folder of this process first; blend_rl.run moves them to
  # <run>/.hydra/ and <run>/train.log (or <run>/.hydra/resume_<k>/ when resuming) once the folder is this run's.
  output_subdir: .hydra-pending-${now:%Y%m%d-%H%M%S-%f}
  job_logging:
    handlers:
      file:
        filename: ${hydra.runtime.output_dir}/${hydra.output_subdir}/train.log
        delay: true          # opened at the first record, once Hydra made the staging folder
  job:
    chdir: false             # runs keep the launch directory as cwd; outputs go to the run folder explicitly
    config:
      override_dirname:
        exclude_keys: [hydra.launcher.n_jobs]
