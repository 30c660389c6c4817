# @package _global_
# A few batches per epoch. ``epochs`` rather than trainer.max_epochs, so that the Separate VAE
# trains 1 + 1 stages too (its trainer must run vae_epochs + predictor_epochs).
debug_mode: limit
epochs: 1
trainer:
  limit_train_batches: 10
  limit_val_batches: 5
tags: [debug]
run_tag: _debug
