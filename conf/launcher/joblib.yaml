# @package _global_
# Parallel jobs on this machine (pip install -e ".[sweep]"). Each job should then use fewer threads.
defaults:
  - override /hydra/launcher: joblib

hydra:
  launcher:
    n_jobs: 2
