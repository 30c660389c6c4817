# @package _global_
# Table III on a 2-core CPU: every game x every model, each game sized by conf/game_budget/<Game>_cpu.yaml
# (Breakout: the full protocol). Each run evaluates itself at the end of fit; for the joint
# evaluation of a game's three imitators on the same episodes use results/run_table3_cpu.sh <Game>.
#   python -m bc_lightning.train experiment=table3_cpu
#   python -m bc_lightning.report multirun/<date>
# The full protocol for GPU machines and clusters: experiment=table3.
defaults:
  - override /budget: cpu

skip_missing_player: true
tags: [table3, cpu]

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      game: BeamRider,Breakout,Enduro,MsPacman,Pong,Qbert,Seaquest,SpaceInvaders
      model: combined,cnn,separate
