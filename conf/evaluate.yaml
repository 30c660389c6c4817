# python -m bc_lightning.evaluate game=Breakout checkpoints=[a.ckpt,b.ckpt]
defaults:
  - paths: default
  - game: Breakout
  - player: embedded
  - data: paper
  - eval@eval.interpolatory: interpolatory
  - eval@eval.extrapolatory: extrapolatory
  - _self_

checkpoints: []                  # imitator checkpoints of any of the three models
conditions: [interpolatory, extrapolatory]
n_envs: 16
workers: 2                       # emulator processes (0: all in this process); same results either way
force: false                     # evaluate even when episode seeds overlap the training data's
eval:
  driver: player                 # imitator: each clone plays and the player observes; adds clone_score
  full_games: 10                 # with driver=imitator: full games (all lives) for the clone's and the player's score

hydra:
  run:
    dir: outputs/evaluate/${game.name}/${now:%Y-%m-%d_%H-%M-%S}
