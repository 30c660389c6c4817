"""The one Player interface: a map from a batch of observations (and the episodes' keys) to actions."""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np


class PlayerLoadError(RuntimeError):
    """A player file is missing, corrupt, or does not fit the game."""


@runtime_checkable
class Player(Protocol):
    """Anything that plays a game: greedily through ``act``, or, for a player that samples, through
    ``act_at(obs, keys)`` (see :func:`act_keyed`) and ``act_policy`` (see :func:`act_policy`).

    Attributes:
        name: a short human-readable label, for logs and results.
        identity: a stable id of the exact weights (for example the file's sha256), used to name
            datasets so that a different player never reuses the wrong data.
        n_actions: the size of the action set the player emits.
    """

    name: str
    identity: str
    n_actions: int

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Map observations uint8 (N, 4, 84, 84), newest frame last, to actions int64 (N,)."""
        ...


def act_keyed(player: Player, obs: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """The player's actions, given each row's key int64 (N, 2): (episode seed, step), -1 when idle.

    A player that samples (a VAE clone at the controls) defines ``act_at(obs, keys)`` and draws
    its randomness from the keys alone, so its play does not depend on the batch, the slot or any
    global RNG. Every other player ignores the keys.
    """
    act_at = getattr(player, "act_at", None)
    return act_at(obs, keys) if act_at is not None else player.act(obs)


class PolicyStep(NamedTuple):
    """One batch of a player's decisions.

    ``actions``: int64 (N,), the selected actions. ``policy``: float32 (N, A), the distribution
    each was drawn from, or ``None`` for a greedy player (one-hot on ``actions``). ``network``:
    float32 (N, A), the network's own softmax (an actor's probabilities, softmax(Q) for a value
    network), or ``None`` where it was not computed (a greedy player's fast path).
    """

    actions: np.ndarray
    policy: np.ndarray | None = None
    network: np.ndarray | None = None


def act_policy(player: Player, obs: np.ndarray, keys: np.ndarray) -> PolicyStep:
    """:func:`act_keyed`, with the distribution of a player that samples (``act_policy(obs, keys)``)."""
    step = getattr(player, "act_policy", None)
    if step is not None:
        return step(obs, keys)
    return PolicyStep(np.asarray(act_keyed(player, obs, keys), np.int64))


def onehot_policy(actions: np.ndarray, n_actions: int) -> np.ndarray:
    """A greedy player's distribution: one-hot on the selected actions int64 (L,), float32 (L, A)."""
    out = np.zeros((len(actions), n_actions), np.float32)
    out[np.arange(len(actions)), actions] = 1.0
    return out


class RandomPlayer:
    """Uniformly random actions from a seeded generator: the baseline a real player must beat."""

    def __init__(self, n_actions: int, seed: int = 0) -> None:
        self.n_actions = n_actions
        self.name = "random"
        self.identity = f"random-{n_actions}-{seed}"
        self._rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self._rng.integers(0, self.n_actions, size=len(obs), dtype=np.int64)


def skill_test_failure(player: Player) -> str | None:
    """Why ``player`` was shipped below its card's skill test (``embed --keep-failing``), or ``None``.

    Only an embedded player with such a card sets ``fails_skill_test``; every other player passes
    or has no card, and labels and summaries then say nothing.
    """
    return getattr(player, "fails_skill_test", None)


def check_player_fits(player: Player, game: str, n_actions: int) -> None:
    """Fail before any step is played when the player's action count does not fit the game."""
    if player.n_actions != n_actions:
        raise PlayerLoadError(
            f"Player {player.name!r} emits {player.n_actions} actions, but {game} has {n_actions}. "
            f"Use a player trained on {game} (player=embedded, player=hub, or player=file "
            f"player.path=<zip of a {game} agent>)."
        )


def player_record(player: Player) -> dict:
    """What a run's results record about its player: name and identity, and, for a loaded file,
    its source, format, full sha256 and (``player=hub``) the revision downloaded."""
    record = getattr(player, "record", None)
    return record() if callable(record) else {"name": player.name, "identity": player.identity}
