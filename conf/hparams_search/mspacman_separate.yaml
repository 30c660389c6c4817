# @package _global_
# Separate VAE, step 1 of 2: tune the VAE by validation reconstruction loss.
#   python -m bc_lightning.train hparams_search=mspacman_separate   # the embedded MsPacman player (player=file player.path=<zip> for another)
# Step 2 (hparams_search=mspacman_separate_predictor) tunes the predictor on the chosen VAE.
# The predictor stage is cut to one epoch here: it does not change the VAE's reconstruction.
defaults:
  - override /game: MsPacman
  - override /model: separate

sweep_name: mspacman_separate   # budget=sweep_cpu's fixed sweep folder: multirun/sweep_mspacman/<sweep_name>
optimized_metric: val/loss_recon
optimized_mode: min
model:
  predictor_epochs: 1

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      model.vae_lr: 1e-5,1e-4,1e-3
      model.vae_l2: 1e-7,1e-6,1e-5,1e-4
