# Any SB3 zip: DQN, QR-DQN (sb3-contrib), PPO, A2C, RL Zoo files. Set player.path=<zip>.
_target_: bc_lightning.players.load_file
path: null
game: ${game.name}
