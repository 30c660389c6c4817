# The RL Zoo DQN agent sb3/dqn-{Game}NoFrameskip-v4 from the Hugging Face Hub, cached locally.
_target_: bc_lightning.players.load_hub
game: ${game.name}
cache_dir: ${paths.cache_dir}/hub
