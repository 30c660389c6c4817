# @package _global_
# python -m bc_lightning.train hparams_search=mspacman_cnn   # the embedded MsPacman player (player=file player.path=<zip> for another)
defaults:
  - override /game: MsPacman
  - override /model: cnn

sweep_name: mspacman_cnn   # budget=sweep_cpu's fixed sweep folder: multirun/sweep_mspacman/<sweep_name>
optimized_metric: val/acc
optimized_mode: max

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      model.lr: 1e-4,1e-3,1e-2
      model.l2: 1e-6,1e-5,1e-4,1e-3
