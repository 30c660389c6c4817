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
  - budget: paper        # cpu: each game's reduced protocol for a 2-core CPU (conf/game_budget)
  - optional game_model: ${game}_${model}   # per-game model overrides (e.g. Pong's CNN)
  - optional game_budget: ${game}_${budget}   # per-game sizes of a reduced budget
  - experiment: null
  - hparams_search: null
  - launcher: null
  - debug: null

seed: 0
epochs: 20             # the paper's 20 (each stage of the Separate VAE gets this many)
ckpt_path: null        # "last" resumes the run in hydra.run.dir from checkpoints/last.ckpt, at the batch it was saved
checkpoint_every_min: 10   # last.ckpt is also saved every this many minutes within an epoch (fractions allowed)
torch_threads: null    # e.g. 1 to run two trainings side by side on 2 cores
tags: []
run_tag: ""            # appended to the run folder's name: experiment=quick sets _quick, debug=... sets _debug
optimized_metric: val/acc    # what a sweep optimizes (the run's return value)
optimized_mode: max
skip_missing_player: false   # true: a game without a player is skipped and listed, not substituted
budget_name: null            # set by a budget that every label names (budget=sweep_cpu)
debug_mode: null             # set by debug=<name>; results.json's label names it
eval:
  driver: player       # imitator: the clone plays, the player observes; adds clone_score to results.json
  full_games: 10       # with driver=imitator: full games for the clone's and the player's full-game score

hydra:
  help:
    header: |
      Usage: python -m bc_lightning.train [group=option ...] [key=value ...]
        Generate (or reuse) the dataset, train an imitator, evaluate it by Algorithm 1, write
        results.json, checkpoints and TensorBoard logs into the run folder it prints.
      Examples:
        python -m bc_lightning.train experiment=quick                 # the whole pipeline in ~3 min
        python -m bc_lightning.train game=Breakout model=combined     # the paper's setting
        python -m bc_lightning.train model=cnn trainer.precision=bf16-mixed torch_threads=1
        python -m bc_lightning.train <same overrides> ckpt_path=last hydra.run.dir=<run folder>  # resume
      Options that matter most: game, model (combined|cnn|separate), player, epochs, seed,
        data.protocol.trajectories, data.train_trajectories, eval.interpolatory.episodes,
        ckpt_path=last, checkpoint_every_min, torch_threads, trainer (default|cpu|gpu|ddp).
      (Hydra's full list of config groups and values follows.)
  run:
    dir: outputs/train/${game.name}/${hydra:runtime.choices.model}/${now:%Y-%m-%d_%H-%M-%S}${run_tag}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${game.name}_${hydra:runtime.choices.model}${run_tag}
  job:
    chdir: false
  callbacks:
    sweep_summary:
      _target_: bc_lightning.sweep.SweepSummary
