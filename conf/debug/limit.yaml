# @package _global_
trainer:
  max_epochs: 2
  limit_train_batches: 10
  limit_val_batches: 5
tags: [debug]
run_tag: _debug
