# A player that ships inside the package (Breakout, Pong). Works offline.
_target_: bc_lightning.players.load_embedded
game: ${game.name}
sha256: null
