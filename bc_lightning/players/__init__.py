"""Players: the one Player interface and the three sources (file, hub, embedded)."""

from bc_lightning.players.base import (
    Player,
    PlayerLoadError,
    RandomPlayer,
    check_player_fits,
)
from bc_lightning.players.sb3 import (
    SB3Player,
    embedded_games,
    load_embedded,
    load_file,
    load_hub,
)

__all__ = [
    "Player",
    "PlayerLoadError",
    "RandomPlayer",
    "SB3Player",
    "check_player_fits",
    "embedded_games",
    "load_embedded",
    "load_file",
    "load_hub",
]
