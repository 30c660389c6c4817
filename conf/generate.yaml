# python -m bc_lightning.generate game=Breakout
defaults:
  - paths: default
  - game: Breakout
  - player: embedded
  - data: paper
  - _self_
  - optional experiment: null

trajectories: null    # default: data.protocol.trajectories

hydra:
  run:
    dir: outputs/generate/${game.name}/${now:%Y-%m-%d_%H-%M-%S}
