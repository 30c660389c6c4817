# python -m bc_lightning.train game=Breakout model=combined
defaults:
  - paths: default
  - game: Breakout
  - model: combined
  - player: embedded
  - data: paper
  - trainer: default
  - callbacks: default
  - logger: tensorboard
  - eval@eval.interpolatory: interpolatory
  - eval@eval.extrapolatory: extrapolatory
  - _self_
  - optional game_model: ${game}_${model}   # per-game model overrides (e.g. Pong's CNN)
  - experiment: null
  - hparams_search: null
  - launcher: null
  - debug: null

seed: 0
epochs: 20             # the paper's 20 (each stage of the Separate VAE gets this many)
ckpt_path: null        # "last" resumes the run in hydra.run.dir from checkpoints/last.ckpt
torch_threads: null    # e.g. 1 to run two trainings side by side on 2 cores
tags: []
optimized_metric: val/acc    # what a sweep optimizes (the run's return value)
optimized_mode: max
skip_missing_player: false   # true: a game without a player is skipped and listed, not substituted
eval:
  driver: player       # imitator: the clone plays, the player observes; adds clone_score to results.json
  full_games: 10       # with driver=imitator: full games for the clone's and the player's full-game score

hydra:
  run:
    dir: outputs/train/${game.name}/${hydra:runtime.choices.model}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${game.name}_${hydra:runtime.choices.model}
  job:
    chdir: false
  callbacks:
    sweep_summary:
      _target_: bc_lightning.sweep.SweepSummary
