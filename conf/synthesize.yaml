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
  help:
    header: |
      Usage: python -m bc_lightning.synthesize ckpt=<combined or separate checkpoint> [key=value ...]
        Synthetic frames from the latent space (Fig. 4) and latent traversals, fitted on the data the
        checkpoint's run trained on; PNGs and TensorBoard in the run folder.
      Examples:
        python -m bc_lightning.synthesize ckpt=outputs/train/Breakout/combined/<date>/checkpoints/last.ckpt
        python -m bc_lightning.synthesize ckpt=<ckpt> prior=standard samples=200
      Options: ckpt, samples, prior (empirical|standard), top_k, max_encode, traversal_steps, seed.
      (Hydra's full list of config groups and values follows.)
  run:
    dir: outputs/synthesize/${game.name}/${now:%Y-%m-%d_%H-%M-%S}
