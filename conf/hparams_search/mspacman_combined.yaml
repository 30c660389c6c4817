# @package _global_
# The paper's tuning of the Combined VAE on MsPacman (Table II came from this):
#   python -m bc_lightning.train hparams_search=mspacman_combined   # the embedded MsPacman player (player=file player.path=<zip> for another)
# A grid with Hydra's basic sweeper; hparams_search=mspacman_combined_optuna uses Optuna instead.
defaults:
  - override /game: MsPacman
  - override /model: combined

sweep_name: mspacman_combined   # budget=sweep_cpu's fixed sweep folder: multirun/sweep_mspacman/<sweep_name>
optimized_metric: val/acc
optimized_mode: max

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      model.lr: 1e-4,1e-3,1e-2
      model.l2: 1e-4,1e-3,1e-2,1e-1
