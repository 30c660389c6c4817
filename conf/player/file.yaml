# A player file on disk: an SB3 zip (DQN, QR-DQN from sb3-contrib, PPO, A2C; SB3 1.0 to 2.x, RL Zoo
# files included) or a Stable-Baselines 2 RL Zoo v1.4 DQN .pkl (the paper's own player family).
# Loaded without running the file's code. Set player.path=<file>.
_target_: bc_lightning.players.load_file
path: null
game: ${game.name}
# Pin the exact file: a different sha256 fails, naming both hashes.
sha256: null
# Only for a zip you trust: let SB3 unpickle it (runs code from the file; needed for custom policies).
trust_pickle: false
# How the player acts: greedy (argmax, the default), sample (its own distribution at
# player.temperature: an actor's softmax, Boltzmann over Q for a DQN) or epsilon (epsilon-greedy,
# player.epsilon, default 0.05). Part of the player's identity: each mode has its own datasets.
policy: greedy
temperature: null
epsilon: null
