"""The eight games of the study and their minimal action sets."""

from __future__ import annotations

#: Game name -> size of its minimal action set (SPEC section 1).
GAMES: dict[str, int] = {
    "BeamRider": 9,
    "Breakout": 4,
    "Enduro": 9,
    "MsPacman": 9,
    "Pong": 6,
    "Qbert": 6,
    "Seaquest": 18,
    "SpaceInvaders": 6,
}


class UnknownGameError(ValueError):
    """Raised for a game outside the study."""


def check_game(game: str) -> str:
    """Return ``game`` unchanged if it is one of the eight, else raise with the list."""
    if game not in GAMES:
        raise UnknownGameError(
            f"Unknown game {game!r}. Supported games: {', '.join(GAMES)}. "
            "Choose one with game=<Name>, for example game=Breakout."
        )
    return game


def env_id(game: str) -> str:
    """The ALE environment id, for example ``BreakoutNoFrameskip-v4``."""
    return f"{check_game(game)}NoFrameskip-v4"


def n_actions(game: str) -> int:
    return GAMES[check_game(game)]


#: Each game's minimal action set, in action-id order, as ALE gives it (``get_action_meanings()``
#: of the environment factory's env; tests/test_envs.py checks this table against the emulator).
ACTION_LABELS: dict[str, tuple[str, ...]] = {
    "BeamRider": ("NOOP", "FIRE", "UP", "RIGHT", "LEFT", "UPRIGHT", "UPLEFT", "RIGHTFIRE", "LEFTFIRE"),
    "Breakout": ("NOOP", "FIRE", "RIGHT", "LEFT"),
    "Enduro": ("NOOP", "FIRE", "RIGHT", "LEFT", "DOWN", "DOWNRIGHT", "DOWNLEFT", "RIGHTFIRE", "LEFTFIRE"),
    "MsPacman": ("NOOP", "UP", "RIGHT", "LEFT", "DOWN", "UPRIGHT", "UPLEFT", "DOWNRIGHT", "DOWNLEFT"),
    "Pong": ("NOOP", "FIRE", "RIGHT", "LEFT", "RIGHTFIRE", "LEFTFIRE"),
    "Qbert": ("NOOP", "FIRE", "UP", "RIGHT", "LEFT", "DOWN"),
    "Seaquest": ("NOOP", "FIRE", "UP", "RIGHT", "LEFT", "DOWN", "UPRIGHT", "UPLEFT", "DOWNRIGHT", "DOWNLEFT", "UPFIRE",
                 "RIGHTFIRE", "LEFTFIRE", "DOWNFIRE", "UPRIGHTFIRE", "UPLEFTFIRE", "DOWNRIGHTFIRE", "DOWNLEFTFIRE"),
    "SpaceInvaders": ("NOOP", "FIRE", "RIGHT", "LEFT", "RIGHTFIRE", "LEFTFIRE"),
}


def action_labels(game: str) -> list[str]:
    """The meanings of ``game``'s minimal action set, in action-id order, e.g. Breakout's
    ``['NOOP', 'FIRE', 'RIGHT', 'LEFT']`` (a table: no emulator is started)."""
    return list(ACTION_LABELS[check_game(game)])
