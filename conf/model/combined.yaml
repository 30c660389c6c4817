# Combined VAE/Predictor, Table II: lr 1e-3, lambda 1e-2, alpha 1000.
_target_: bc_lightning.models.combined.CombinedVAE
n_actions: ${game.n_actions}
game: ${game.name}
latent_dim: 32
lr: 1.0e-3
l2: 1.0e-2
alpha: 1000.0
predictor_hidden: 32
# The paper's code predicted from the sampled z; true switches to z_mean.
predict_from_mean: false
