# @package _global_
# The full pipeline in a few minutes on a laptop CPU: a small dataset, 1 epoch (1+1 stages for
# the Separate VAE), a few evaluation episodes. python -m bc_lightning.train experiment=quick
data:
  protocol:
    trajectories: 18        # keeps the 4:1:1 start mix: 12/3/3, split 10+2+2 / 2+1+1
    max_steps: 2000
  n_envs: 6
epochs: 1
trainer:
  limit_train_batches: 40
  limit_val_batches: 10
  log_every_n_steps: 10
eval:
  interpolatory:
    episodes: 6
  extrapolatory:
    episodes: 3
callbacks:
  algorithm1:
    n_envs: 6
  progress_bar: null
tags: [quick]
run_tag: _quick   # outputs/train/.../<date>_quick: never mistaken for a full run
