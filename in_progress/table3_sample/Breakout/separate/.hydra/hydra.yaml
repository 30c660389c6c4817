hydra:
  run:
    dir: outputs/table3_sample/Breakout/separate
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${game.name}_${hydra:runtime.choices.model}${run_tag}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: ${hydra.job.name}
    header: "Usage: python -m bc_lightning.train [group=option ...] [key=value ...]\n\
      \  Generate (or reuse) the dataset, train an imitator, evaluate it by Algorithm\
      \ 1, write\n  results.json, checkpoints and TensorBoard logs into the run folder\
      \ it prints.\nExamples:\n  python -m bc_lightning.train experiment=quick   \
      \              # the whole pipeline in ~3 min\n  python -m bc_lightning.train\
      \ game=Breakout model=combined     # the paper's setting\n  python -m bc_lightning.train\
      \ model=cnn trainer.precision=bf16-mixed torch_threads=1\n  python -m bc_lightning.train\
      \ <same overrides> ckpt_path=last hydra.run.dir=<run folder>  # resume\nOptions\
      \ that matter most: game, model (combined|cnn|separate), player, epochs, seed,\n\
      \  data.protocol.trajectories, data.train_trajectories, eval.interpolatory.episodes,\n\
      \  ckpt_path=last, checkpoint_every_min, torch_threads, trainer (default|cpu|gpu|ddp).\n\
      (Hydra's full list of config groups and values follows.)\n"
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
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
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
    sweep_summary:
      _target_: bc_lightning.sweep.SweepSummary
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.run.dir=outputs/table3_sample/Breakout/separate
    - hydra.mode=RUN
    task:
    - model=separate
    - game=Breakout
    - budget=cpu
    - player.policy=sample
    - callbacks.progress_bar=null
    - callbacks.algorithm1=null
    - ckpt_path=last
  job:
    name: train
    chdir: false
    override_dirname: budget=cpu,callbacks.algorithm1=null,callbacks.progress_bar=null,ckpt_path=last,game=Breakout,model=separate,player.policy=sample
    id: ???
    num: ???
    config_name: train
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/compute
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/compute/bc_lightning/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: /work/compute/outputs/table3_sample/Breakout/separate
    choices:
      debug: null
      launcher: null
      hparams_search: null
      experiment: null
      budget: cpu
      eval@eval.extrapolatory: extrapolatory
      eval@eval.interpolatory: interpolatory
      logger: tensorboard
      callbacks: default
      trainer: default
      data: paper
      rules: paper
      player: embedded
      model: separate
      game: Breakout
      paths: default
      game_budget: Breakout_cpu
      game_model: Breakout_separate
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
