# python -m bc_lightning.identify game=Breakout players=[embedded,random,file:/path/a.zip]
# Each player gets the training app's dataset and clone (model=cnn by default, model=combined as
# an option); held-out trajectories are scored under every clone; player j drives for every clone.
defaults:
  - paths: default
  - game: Breakout
  - model: cnn
  - data: paper
  - trainer: default
  - callbacks: default
  - logger: tensorboard
  - eval@eval.interpolatory: interpolatory      # the cross-imitation episodes
  - eval@eval.heldout: interpolatory            # the held-out trajectories to identify
  - identify: default
  - model@identify.pooled_model: combined       # the latent space coloured by player (identify.pooled_vae=true)
  - _self_
  - experiment: null
  - debug: null

# The players to tell apart: embedded, hub, random, random:<seed>, file:<zip>, or {_target_: ..., name: ...}
players: [embedded, random]
player: null            # set for each clone from its entry in players
seed: 0                 # clone k trains with seed + k
epochs: 20
ckpt_path: null
checkpoint_every_min: 10   # each clone's last.ckpt is also saved every this many minutes
torch_threads: null
run_tag: ""
debug_mode: null
skip_missing_player: false
tags: [identify]

callbacks:
  algorithm1: null      # cross-imitation replaces the per-clone evaluation

eval:
  driver: player        # not used by identify itself (cross-imitation: the player drives)
  full_games: 10
  heldout:
    name: heldout
    episodes: 60        # per player; player k's seeds derive from seed + k
    seed: 3000003
  interpolatory:
    episodes: 30        # per driver, all clones on the same episodes (the paper's Table III uses 300)

hydra:
  help:
    header: |
      Usage: python -m bc_lightning.identify game=<Game> players=[<player>,<player>,...] [key=value ...]
        Who is playing? One clone per player (model=cnn, or model=combined); held-out trajectories
        identified by the clones' likelihoods against the number of steps observed; cross-imitation.
        Writes identify.json, identify.md, accuracy.csv and the PNGs into the run folder it prints.
      Players: embedded, embedded:<variant>, hub, random, random:<seed>, file:<SB3 .zip or SB2 zoo .pkl>.
      Examples:
        python -m bc_lightning.identify game=Breakout players=[embedded,random]
        python -m bc_lightning.identify game=Breakout players=[embedded,embedded:ppo-s1-100k] model=combined
      Options: players, model, epochs, data.protocol.trajectories, eval.heldout.episodes,
        eval.interpolatory.episodes, identify.cross_imitation, identify.pooled_vae, seed.
      (Hydra's full list of config groups and values follows.)
  run:
    dir: outputs/identify/${game.name}/${hydra:runtime.choices.model}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/identify/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}
  job:
    chdir: false
