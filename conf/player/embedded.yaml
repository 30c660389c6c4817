# A player that ships inside the package: one per game, all eight (and the Breakout ladder's variants). Works offline.
_target_: bc_lightning.players.load_embedded
game: ${game.name}
# null (or "default"): bc_lightning/players/embedded/<Game>.zip; <name>: <Game>-<name>.zip (card <Game>-<name>.json)
variant: null
sha256: null
# How the player acts: greedy (argmax, the default), sample (its own distribution at
# player.temperature: an actor's softmax, Boltzmann over Q for a DQN) or epsilon (epsilon-greedy,
# player.epsilon, default 0.05). Part of the player's identity: each mode has its own datasets.
policy: greedy
temperature: null
epsilon: null
