hydra:
  run:
    dir: docs/results/pusher/modes/stage2/seed9_q_init
  sweep:
    dir: multirun/${hydra.runtime.choices.experiment}/${now:%Y-%m-%d}_${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.output_subdir}/train.log
        delay: true
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: RUN
  searchpath: []
  callbacks:
    validate:
      _target_: blend_rl.callbacks.ValidateCallback
    folder_check:
      _target_: blend_rl.callbacks.FolderCheck
  output_subdir: .hydra-pending-${now:%Y%m%d-%H%M%S-%f}
  overrides:
    hydra:
    - hydra.run.dir=docs/results/pusher/modes/stage2/seed9_q_init
    - hydra.mode=RUN
    task:
    - experiment=pusher_blend
    - algo.frames=20000
    - algo.subpolicy_frames=30000
    - algo.init_random_frames=2000
    - algo.eval_every=1000
    - algo.eval_episodes=5
    - progress=false
    - threads=1
    - seed=9
    - shaping.modes=[q_init]
    - shaping.subpolicies_from=docs/results/pusher/modes/stage1
  job:
    name: train
    chdir: false
    override_dirname: algo.eval_episodes=5,algo.eval_every=1000,algo.frames=20000,algo.init_random_frames=2000,algo.subpolicy_frames=30000,experiment=pusher_blend,progress=false,seed=9,shaping.modes=[q_init],shaping.subpolicies_from=docs/results/pusher/modes/stage1,threads=1
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys:
        - hydra.launcher.n_jobs
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/main
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/main/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: /work/main/docs/results/pusher/modes/stage2/seed9_q_init
    choices:
      experiment: pusher_blend
      checkpoint: default
      schema/checkpoint@checkpoint: checkpoint
      collector: single
      schema/collector@collector: collector
      logger: tensorboard
      schema/logger@logger: logger
      shaping: all
      schema/shaping@shaping: shaping
      algo: sac
      schema/algo@algo: sac
      env: pusher
      schema/env@env: gym
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
