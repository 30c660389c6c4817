# python -m bc_lightning.generate game=Breakout
defaults:
  - paths: default
  - game: Breakout
  - player: embedded
  - data: paper
  - _self_
  - budget: paper        # cpu: the trajectories of each game's reduced protocol (conf/game_budget)
  - optional game_budget: ${game}_${budget}
  - optional experiment: null

trajectories: null    # default: data.protocol.trajectories

hydra:
  help:
    header: |
      Usage: python -m bc_lightning.generate [game=Breakout] [player=...] [key=value ...]
        Generate, resume or reuse the dataset of the configured player and protocol in the cache.
      Examples:
        python -m bc_lightning.generate game=Breakout
        python -m bc_lightning.generate game=Pong data.protocol.trajectories=60 data.workers=4
      Options: game, player, trajectories, data.protocol.*, data.n_envs, data.workers, data.env_backend, paths.cache_dir.
      (Hydra's full list of config groups and values follows.)
  run:
    dir: outputs/generate/${game.name}/${now:%Y-%m-%d_%H-%M-%S}
