paths:
  cache_dir: ~/.cache/bc_lightning
  output_dir: ${hydra:runtime.output_dir}
game:
  name: Breakout
  n_actions: 4
model:
  _target_: bc_lightning.models.separate.SeparateVAE
  n_actions: ${game.n_actions}
  game: ${game.name}
  latent_dim: 32
  vae_lr: 0.0001
  vae_l2: 1.0e-06
  pred_lr: 0.01
  pred_l2: 1.0e-06
  vae_epochs: ${epochs}
  predictor_epochs: ${epochs}
  predict_from_mean: false
player:
  _target_: bc_lightning.players.load_embedded
  game: ${game.name}
  variant: null
  sha256: null
  policy: sample
  temperature: null
  epsilon: null
rules:
  sticky_p: 0.25
  terminal_on_life_loss: true
  max_steps: 27000
data:
  cache_root: ${paths.cache_dir}/datasets
  n_envs: 16
  workers: 2
  verify: full
  protocol:
    trajectories: 300
    conditions:
    - - 0
      - 4
    - - 75
      - 1
    - - 100
      - 1
    sticky_p: ${rules.sticky_p}
    terminal_on_life_loss: ${rules.terminal_on_life_loss}
    max_steps: ${rules.max_steps}
    seed: 0
  split:
    val_fraction: 0.2
    seed: 0
  train_trajectories: null
  batch_size: 32
  num_workers: 0
  pin_memory: false
  shuffle_seed: 0
  source: play
  minari_id: null
  dataset_dir: null
trainer:
  _target_: lightning.pytorch.Trainer
  default_root_dir: ${paths.output_dir}
  max_epochs: ${epochs}
  accelerator: auto
  devices: 1
  precision: 32-true
  deterministic: warn
  log_every_n_steps: 50
  num_sanity_val_steps: 0
  use_distributed_sampler: false
callbacks:
  model_checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: best-epoch{epoch:02d}
    monitor: val/acc
    mode: max
    save_last: false
    save_top_k: 1
    auto_insert_metric_name: false
  last_checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: last
    monitor: null
    save_top_k: 1
    every_n_epochs: 1
    enable_version_counter: false
  timed_checkpoint:
    _target_: bc_lightning.callbacks.TimedCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: last
    monitor: null
    save_top_k: 1
    enable_version_counter: false
    train_time_interval:
      _target_: datetime.timedelta
      minutes: ${checkpoint_every_min}
  resume_state:
    _target_: bc_lightning.callbacks.ResumeState
    dirpath: ${paths.output_dir}/checkpoints
  lr_monitor:
    _target_: lightning.pytorch.callbacks.LearningRateMonitor
    logging_interval: step
  progress_bar: null
  finite_guard:
    _target_: bc_lightning.callbacks.FiniteLossGuard
  stage_checkpoint:
    _target_: bc_lightning.models.separate.StageCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
  synthetic_frames:
    _target_: bc_lightning.callbacks.SyntheticFrames
    samples: 200
    top_k: 2
    output_dir: ${paths.output_dir}
  algorithm1: null
logger:
  _target_: bc_lightning.tensorboard_logger.RunTensorBoardLogger
  save_dir: ${paths.output_dir}
  run_name: null
eval:
  interpolatory:
    name: interpolatory
    episodes: 300
    conditions:
    - - 0
      - 4
    - - 75
      - 1
    - - 100
      - 1
    seed: 1000001
    sticky_p: ${rules.sticky_p}
    terminal_on_life_loss: ${rules.terminal_on_life_loss}
    max_steps: ${rules.max_steps}
  extrapolatory:
    name: extrapolatory
    episodes: 300
    conditions:
    - - 150
      - 1
    seed: 2000002
    sticky_p: ${rules.sticky_p}
    terminal_on_life_loss: ${rules.terminal_on_life_loss}
    max_steps: ${rules.max_steps}
  driver: player
  full_games: 10
seed: 0
epochs: 20
ckpt_path: last
checkpoint_every_min: 10
torch_threads: 1
tags: []
run_tag: ''
optimized_metric: val/acc
optimized_mode: max
skip_missing_player: false
budget_name: null
debug_mode: null
