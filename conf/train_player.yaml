# python -m bc_lightning.player game=Breakout
defaults:
  - game: Breakout
  - _self_

algo: ppo               # ppo (default), qrdqn or dqn: the block of that name below gives its hyperparameters
steps: 1000000          # agent steps (SB3 timesteps over all envs); the lr and clip schedules decay over them
stop_at: null           # end this segment at N steps (a multiple of checkpoint_every), keeping the schedule
                        # of `steps`: a snapshot to ship now, and the same command without it goes on to `steps`
seed: 0
out_dir: players_out/${game.name}
checkpoint_every: 100000
log_every: 20000
torch_threads: null     # e.g. 1 to run two trainings side by side on 2 cores
precision: fp32         # bf16 (algo=ppo only): the PPO updates' CNN in bf16 autocast (faster on CPUs with AMX); weights stay fp32
device: auto            # where PPO trains: auto (cuda if a GPU is visible, else cpu), cpu or cuda
subprocess_envs: false  # true: the 8 games step in worker processes (same games; faster where cores are spare)
evaluate_only: false    # score an existing ${out_dir}/${game.name}.zip (or evaluate_path) and print the card
evaluate_path: null
write_card: false       # with evaluate_only: write the re-scored card back over ${out_dir}/${game.name}.json
eval_episodes: 10
eval_seed: 10000

# RL Zoo hyperparameters for Atari PPO; lin_ schedules decay over whatever `steps` is.
ppo:
  n_envs: 8
  n_steps: 128
  n_epochs: 4
  batch_size: 256
  learning_rate: 2.5e-4   # lin_2.5e-4
  clip_range: 0.1         # lin_0.1
  vf_coef: 0.5
  ent_coef: 0.01

# RL Zoo (rl-baselines3-zoo hyperparams/qrdqn.yml, atari) for QR-DQN: exploration_fraction 0.025 of
# n_timesteps 1e7, optimize_memory_usage True, CnnPolicy, frame_stack 4; everything else sb3-contrib's
# defaults, written out here. One departure: buffer_size.
qrdqn:
  n_envs: 1
  learning_rate: 5.0e-5
  buffer_size: 300000     # zoo: 1M (the default), about 28 GB of stacks even memory-optimized, more than a
                          # 24 GB machine. 300k is 8.5 GB (measured peak: the card's peak_rss_mb), leaving room
                          # for a second training and the test suite, and still 3x the zoo DQN's 100k buffer
  learning_starts: 100
  batch_size: 32
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 10000
  exploration_steps: 250000   # zoo: exploration_fraction 0.025 of its 1e7 steps; epsilon 1 -> 0.01 over these
  exploration_final_eps: 0.01
  n_quantiles: 200
  optimize_memory_usage: true
  refill_steps: 20000     # a resumed run's buffer refill before its first update (not in the zoo: its runs
                          # never resume). learning_starts (100) would train a grown network on 100 frames;
                          # the refill's steps count against `steps` and epsilon's schedule, so each resume
                          # spends 20k steps (2% of 1M, about a minute: no updates) without learning

# RL Zoo (hyperparams/dqn.yml, atari) for DQN, as written there; max_grad_norm is SB3's default.
dqn:
  n_envs: 1
  learning_rate: 1.0e-4
  buffer_size: 100000     # the zoo's: 2 x 2.8 GB of stacks (obs and next obs, not memory-optimized)
  learning_starts: 100000
  batch_size: 32
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 1000
  exploration_steps: 1000000  # zoo: exploration_fraction 0.1 of its 1e7 steps
  exploration_final_eps: 0.01
  max_grad_norm: 10
  optimize_memory_usage: false
  refill_steps: null      # null: learning_starts

hydra:
  help:
    header: |
      Usage: python -m bc_lightning.player game=<game> [algo=ppo|qrdqn|dqn] [steps=N] [key=value ...]
        Train a player on this project's environment factory; writes its zip and card. Re-running
        the same command resumes from the latest checkpoint.
      Examples:
        python -m bc_lightning.player game=MsPacman steps=10000000
        python -m bc_lightning.player game=MsPacman algo=qrdqn steps=1000000 out_dir=players_out/MsPacman-qrdqn
        python -m bc_lightning.player game=Breakout evaluate_only=true evaluate_path=bc_lightning/players/embedded/Breakout.zip
      (Hydra's full list of config groups and values follows.)
  run:
    dir: outputs/player/${game.name}/${now:%Y-%m-%d_%H-%M-%S}
