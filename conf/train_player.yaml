# python -m bc_lightning.player game=Breakout
defaults:
  - game: Breakout
  - _self_

steps: 1000000          # agent steps (SB3 timesteps over all envs); the lr and clip schedules decay over them
stop_at: null           # end this segment at N steps (a multiple of checkpoint_every), keeping the schedule
                        # of `steps`: a snapshot to ship now, and the same command without it goes on to `steps`
seed: 0
out_dir: players_out/${game.name}
checkpoint_every: 100000
log_every: 20000
torch_threads: null     # e.g. 1 to run two trainings side by side on 2 cores
precision: fp32         # bf16: the PPO updates' CNN in bf16 autocast (faster on CPUs with AMX); weights stay fp32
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

hydra:
  help:
    header: |
      Usage: python -m bc_lightning.player game=<game> [steps=N] [key=value ...]
        Train a PPO player on this project's environment factory; writes its zip and card. Re-running
        the same command resumes from the latest checkpoint.
      Examples:
        python -m bc_lightning.player game=MsPacman steps=10000000
        python -m bc_lightning.player game=Breakout evaluate_only=true evaluate_path=bc_lightning/players/embedded/Breakout.zip
      (Hydra's full list of config groups and values follows.)
  run:
    dir: outputs/player/${game.name}/${now:%Y-%m-%d_%H-%M-%S}
