# blend_rl root config. Every run: python train.py [experiment=NAME] [group=option] [key=value ...]
defaults:
  - base_config              # structured schema (blend_rl/config.py): typed keys, unknown keys rejected
  - _self_                   # the hydra settings below (every key's default: the schema), then the groups
  - env: taxi                # environment and its reward split into sub-rewards (conf/env/)
  - algo: tabular_soft_q     # learner for sub-policies and composite (conf/algo/)
  - shaping: all             # composition modes to learn/compare (conf/shaping/)
  - logger: tensorboard      # where scalars go (conf/logger/)
  - experiment: taxi_blend   # what to run (conf/experiment/); sets the groups above to a tested combination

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
