# @package _global_
# Optuna (TPE) instead of the grid; needs `pip install -e ".[sweep]"`.
#   python -m bc_lightning.train hparams_search=mspacman_combined_optuna player=file player.path=<zip>
defaults:
  - override /game: MsPacman
  - override /model: combined
  - override /hydra/sweeper: optuna

sweep_name: mspacman_combined_optuna   # budget=sweep_cpu's fixed sweep folder: multirun/sweep_mspacman/<sweep_name>
optimized_metric: val/acc
optimized_mode: max

hydra:
  mode: MULTIRUN
  sweeper:
    direction: maximize
    n_trials: 20
    n_jobs: 1
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 0
    params:
      model.lr: tag(log, interval(1e-4, 1e-2))
      model.l2: tag(log, interval(1e-4, 1e-1))
