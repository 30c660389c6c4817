# A player that ships inside the package: one per game, all eight (and the Breakout ladder's variants). Works offline.
_target_: bc_lightning.players.load_embedded
game: ${game.name}
# null (or "default"): bc_lightning/players/embedded/<Game>.zip; <name>: <Game>-<name>.zip (card <Game>-<name>.json)
variant: null
sha256: null
