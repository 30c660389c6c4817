# @package _global_
# Table II: Pong's CNN was tuned apart from the others.
model:
  lr: 1.0e-4
  l2: 1.0e-8
