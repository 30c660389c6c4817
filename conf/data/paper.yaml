# SPEC section 3: 300 trajectories, 200 normal starts, 50 after 75 and 50 after 100 random actions.
defaults:
  - /rules@_global_.rules: paper
cache_root: ${paths.cache_dir}/datasets
n_envs: 16            # environments stepped in lockstep during generation
workers: 2            # emulator processes for those envs (0: all in this process), or C++ threads; same bytes either way
env_backend: python   # or ale_vector: ale-py's C++ threads, the same bytes (README, 'Emulator backends')
verify: full          # full: checksums on open; size: sizes only; none
protocol:
  trajectories: 300
  # A cycle of [random_actions, share]: 4 normal, 1 after 75, 1 after 100 -> 200/50/50 of 300.
  conditions: [[0, 4], [75, 1], [100, 1]]
  sticky_p: ${rules.sticky_p}                            # the rules: conf/rules/paper.yaml
  terminal_on_life_loss: ${rules.terminal_on_life_loss}
  max_steps: ${rules.max_steps}
  seed: 0             # each trajectory's seed derives from (seed, index)
split:
  val_fraction: 0.2   # by trajectory, stratified by start condition: 160+40+40 / 40+10+10
  seed: 0
train_trajectories: null   # null: the split's 240; Fig. 3: the first n of a nested seeded order (more generated when larger)
batch_size: 32
num_workers: 0
pin_memory: false
shuffle_seed: 0
# What the prediction term learns. selected: the player's selected action (the paper's). distribution:
# the distribution the player drew it from, as its dataset records it (soft targets, a distillation;
# for a greedy player one-hot, the same loss). Labelled as a departure; play recorded elsewhere has none.
targets: selected
# Where the play comes from. play: the configured player plays the protocol above here.
# dataset: a folder in the project's format (import_atari_head writes them); minari: a local Minari
# dataset (its id under $MINARI_DATASETS_PATH, or its folder), converted once into the cache. Recorded
# play has no live player, so the imitator is scored by offline agreement instead of Algorithm 1.
source: play
minari_id: null
dataset_dir: null
