"""Players: the one Player interface, the one pickle-free loader and the three sources (file, hub, embedded)."""

from bc_lightning.players.player_interface import (
    Player,
    PlayerLoadError,
    RandomPlayer,
    check_player_fits,
    player_record,
)
from bc_lightning.players.loader import FilePlayer, GreedyPolicy, load_player, load_policy
from bc_lightning.players.sources import (
    embedded_games,
    embedded_variants,
    load_embedded,
    load_file,
    load_hub,
)

__all__ = [
    "FilePlayer",
    "GreedyPolicy",
    "Player",
    "PlayerLoadError",
    "RandomPlayer",
    "check_player_fits",
    "embedded_games",
    "embedded_variants",
    "load_embedded",
    "load_file",
    "load_hub",
    "load_player",
    "load_policy",
    "player_record",
]
