# Separate VAE/Predictor, Table II: VAE lr 1e-4, lambda 1e-6; predictor lr 1e-2, lambda 1e-6.
# The trainer's max_epochs must equal vae_epochs + predictor_epochs.
_target_: bc_lightning.models.separate.SeparateVAE
n_actions: ${game.n_actions}
game: ${game.name}
latent_dim: 32
vae_lr: 1.0e-4
vae_l2: 1.0e-6
pred_lr: 1.0e-2
pred_l2: 1.0e-6
vae_epochs: ${epochs}
predictor_epochs: ${epochs}
predict_from_mean: false
