# CNN imitator (the player's architecture from scratch), Table II: lr 1e-3, lambda 1e-4.
_target_: bc_lightning.models.cnn.CNNImitator
n_actions: ${game.n_actions}
game: ${game.name}
lr: 1.0e-3
l2: 1.0e-4
