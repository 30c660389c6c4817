# The closest public stand-in (SB3 RL Zoo DQN) for the paper's player: sb3/dqn-{Game}NoFrameskip-v4
# from the Hugging Face Hub, cached locally. Not the paper's player: that was a Stable-Baselines 2
# zoo v1.4 DQN trained a further 10^7 steps (use player=file player.path=<its .pkl>).
# The revision downloaded is recorded in the run's results.
_target_: bc_lightning.players.load_hub
game: ${game.name}
cache_dir: ${paths.cache_dir}/hub
sha256: null
trust_pickle: false
# How the player acts: greedy (argmax, the default), sample (its own distribution at
# player.temperature: an actor's softmax, Boltzmann over Q for a DQN) or epsilon (epsilon-greedy,
# player.epsilon, default 0.05). Part of the player's identity: each mode has its own datasets.
policy: greedy
temperature: null
epsilon: null
