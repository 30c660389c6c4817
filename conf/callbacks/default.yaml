model_checkpoint:   # the best epoch by validation accuracy: best-epochNN.ckpt
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best-epoch{epoch:02d}
  monitor: val/acc
  mode: max
  save_last: false   # Lightning's save_last only copies a top-k save, so last.ckpt would lag behind
  save_top_k: 1
  auto_insert_metric_name: false
last_checkpoint:    # the end of every epoch, overwritten: last.ckpt is the final model; ckpt_path=last resumes it
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: last
  monitor: null
  save_top_k: 1
  every_n_epochs: 1
  enable_version_counter: false   # a resumed run overwrites last.ckpt instead of writing last-v1.ckpt
timed_checkpoint:   # last.ckpt again every checkpoint_every_min minutes within an epoch
  _target_: bc_lightning.callbacks.TimedCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: last
  monitor: null
  save_top_k: 1
  enable_version_counter: false
  train_time_interval:
    _target_: datetime.timedelta
    minutes: ${checkpoint_every_min}
resume_state:       # RNG states and wall time in every checkpoint; Ctrl-C/SIGTERM saves last.ckpt and stops
  _target_: bc_lightning.callbacks.ResumeState
  dirpath: ${paths.output_dir}/checkpoints
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
progress_bar:
  _target_: bc_lightning.callbacks.RunProgressBar
finite_guard:
  _target_: bc_lightning.callbacks.FiniteLossGuard
stage_checkpoint:   # keeps the Separate VAE's stage-1 checkpoint; a no-op for the other models
  _target_: bc_lightning.models.separate.StageCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
synthetic_frames:   # a VAE's synthetic frames at the end (a small Fig. 4); nothing for the CNN
  _target_: bc_lightning.callbacks.SyntheticFrames
  samples: 200
  top_k: 2
  output_dir: ${paths.output_dir}
algorithm1:
  _target_: bc_lightning.evaluation.callback.Algorithm1Callback
  player: ${player}
  game: ${game.name}
  conditions:
    interpolatory: ${eval.interpolatory}
    extrapolatory: ${eval.extrapolatory}
  n_envs: 16
  workers: 2               # emulator processes (0: all in this process)
  env_backend: ${data.env_backend} # the data group's emulator backend (data.env_backend)
  every_n_epochs: 0        # e.g. 5: a cheap evaluation every 5 epochs
  periodic_episodes: 30
  output_dir: ${paths.output_dir}
  force: false
  driver: ${eval.driver}   # imitator: the clone plays (clone_score in results.json)
  full_games: ${eval.full_games}
