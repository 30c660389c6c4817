# @package _global_
# One batch of train and val, no checkpoints written to disk by Lightning.
trainer:
  fast_dev_run: true
tags: [debug]
run_tag: _debug
