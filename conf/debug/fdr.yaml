# @package _global_
# One batch of train and val, no checkpoints written to disk by Lightning. Like
# lightning-hydra-template's debug/fdr: no logger (so no learning-rate monitor either), and no
# 600-episode Algorithm-1 evaluation.
debug_mode: fdr
trainer:
  fast_dev_run: true
logger: null
callbacks:
  lr_monitor: null
  algorithm1: null
tags: [debug]
run_tag: _debug
