# @package _global_
# Separate VAE, step 2 of 2: tune the predictor by validation accuracy on the VAE chosen in
# step 1. Pass the winner: model.vae_lr=<lr> model.vae_l2=<l2>. Training is seeded, so each point
# retrains exactly that VAE before its predictor stage.
defaults:
  - override /game: MsPacman
  - override /model: separate

sweep_name: mspacman_separate_predictor   # budget=sweep_cpu's fixed sweep folder: multirun/sweep_mspacman/<sweep_name>
optimized_metric: val/acc
optimized_mode: max

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      model.pred_lr: 1e-3,1e-2,1e-1
      model.pred_l2: 1e-7,1e-6,1e-5,1e-4
