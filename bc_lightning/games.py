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


def action_labels(game: str) -> list[str]:
    """The meanings of ``game``'s minimal action set, in action-id order, e.g. Breakout's
    ``['NOOP', 'FIRE', 'RIGHT', 'LEFT']``, read from the emulator."""
    from bc_lightning.envs import make_env

    env = make_env(game)
    try:
        return list(env.unwrapped.get_action_meanings())
    finally:
        env.close()
