# python -m bc_lightning.evaluate game=Breakout checkpoints=[a.ckpt,b.ckpt]
defaults:
  - paths: default
  - game: Breakout
  - player: embedded
  - data: paper
  - eval@eval.interpolatory: interpolatory
  - eval@eval.extrapolatory: extrapolatory
  - _self_
  - budget: paper        # cpu: the episodes (and data) of each game's reduced protocol (conf/game_budget)
  - optional game_budget: ${game}_${budget}
  - optional experiment: null   # e.g. quick: its data and evaluation sizes

checkpoints: []                  # imitator checkpoints of any of the three models
conditions: [interpolatory, extrapolatory]
n_envs: 16
workers: 2                       # emulator processes (0: all in this process); same results either way
env_backend: ${data.env_backend} # the data group's emulator backend (data.env_backend)
force: false                     # evaluate even when episode seeds overlap the training data's
eval:
  driver: player                 # imitator: each clone plays and the player observes; adds clone_score
  full_games: 10                 # with driver=imitator: full games (all lives) for the clone's and the player's score

hydra:
  help:
    header: |
      Usage: python -m bc_lightning.evaluate checkpoints=[a.ckpt,b.ckpt] [game=Breakout] [key=value ...]
        Algorithm 1 for saved imitators, side by side on the same episodes; writes results.json,
        eval_per_episode.csv and confusion matrices into the run folder.
      Examples:
        python -m bc_lightning.evaluate game=Breakout checkpoints=[outputs/train/Breakout/combined/<date>/checkpoints/last.ckpt]
        python -m bc_lightning.evaluate checkpoints=[a.ckpt] conditions=[extrapolatory] eval.extrapolatory.episodes=30
      Options: checkpoints, conditions, eval.<condition>.episodes, n_envs, workers, env_backend, player, force.
      (Hydra's full list of config groups and values follows.)
  run:
    dir: outputs/evaluate/${game.name}/${now:%Y-%m-%d_%H-%M-%S}
