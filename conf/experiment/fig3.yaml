# @package _global_
# Fig. 3: Breakout validation accuracy of the Combined VAE against the number of training
# trajectories (validation set fixed; extra trajectories generated with the same start mix).
#   python -m bc_lightning.train experiment=fig3
#   python -m bc_lightning.report --fig3 multirun/<date>
defaults:
  - override /game: Breakout
  - override /model: combined

tags: [fig3]

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      data.train_trajectories: 60,120,240,480,900
