# python -m bc_lightning.synthesize ckpt=<combined (or separate) checkpoint> [game=Breakout]
defaults:
  - paths: default
  - game: Breakout
  - player: embedded
  - data: paper
  - _self_

ckpt: ???
samples: 1000            # latents drawn
prior: empirical         # empirical: N(mu, Sigma) of the training set's latent means; standard: N(0, I)
top_k: 5                 # stacks shown per action group
max_encode: 50000        # training samples used to fit mu and Sigma (null: all)
traversal_steps: 7       # points on each latent's -3 sigma .. +3 sigma sweep
seed: 0

hydra:
  run:
    dir: outputs/synthesize/${game.name}/${now:%Y-%m-%d_%H-%M-%S}
