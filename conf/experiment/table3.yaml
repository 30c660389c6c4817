# @package _global_
# Table III: every game x every model with the paper's protocol.
#   python -m bc_lightning.train experiment=table3 [launcher=joblib | launcher=slurm]
#   python -m bc_lightning.report multirun/<date>
# Games without a player are skipped and listed (results.json says so); nothing is substituted.
skip_missing_player: true
tags: [table3]

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      game: BeamRider,Breakout,Enduro,MsPacman,Pong,Qbert,Seaquest,SpaceInvaders
      model: combined,cnn,separate
