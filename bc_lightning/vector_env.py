"""The one factory of lockstep environments: in-process, over emulator worker processes, or on
ale-py's C++ vector env.

The only module that imports :mod:`bc_lightning.envs` (the in-process ``AtariVecEnv``),
:mod:`bc_lightning.envs_workers` (``ParallelAtariVecEnv``, which itself runs ``AtariVecEnv``s) and
:mod:`bc_lightning.envs_ale_vector` (``ThreadedAtariVecEnv``) together, so that none imports another's user.
"""

from __future__ import annotations

import enum

from bc_lightning.env_rules import PAPER_RULES, EnvRules
from bc_lightning.envs import AtariVecEnv, LockstepEnv
from bc_lightning.envs_ale_vector import ALE_VECTOR_GAMES, LanedAtariVecEnv
from bc_lightning.envs_workers import ParallelAtariVecEnv

#: ``python``: the factory's own env (the default: on a 2-core CPU it generates faster, README
#: 'Emulator backends'); ``ale_vector``: the C++ threads, the same bytes, for the games where that is
#: exact (:data:`~bc_lightning.envs_ale_vector.ALE_VECTOR_GAMES`).
BACKENDS = ("python", "ale_vector")


def resolve_backend(game: str, backend: str | enum.Enum = "python") -> str:
    """The backend's name, checked: ``ale_vector`` is refused for a game where it is not exact,
    since it would not give the factory's bytes."""
    backend = getattr(backend, "value", backend)
    if backend not in BACKENDS:
        raise ValueError(f"env_backend={backend!r}: give one of {', '.join(BACKENDS)}")
    if backend == "ale_vector" and game not in ALE_VECTOR_GAMES:
        raise ValueError(f"env_backend=ale_vector is not exact for {game}; use python "
                         f"(exact: {', '.join(sorted(ALE_VECTOR_GAMES))})")
    return backend


def make_vec_env(
    game: str,
    n_envs: int,
    rules: EnvRules = PAPER_RULES,
    *,
    workers: int = 0,
    backend: str | enum.Enum = "python",
) -> LockstepEnv:
    """The lockstep env that generation and evaluation use. Every choice gives the same
    observations and results bit for bit; only the wall time differs.

    ``backend``: see :func:`resolve_backend`. On ``ale_vector`` the games run in C++ threads of this
    process, in two lanes that the rollout plays in turn (the player decides for one while the
    other is emulated), each lane with ``max(1, workers // 2)`` threads. On ``python``, ``workers=0`` plays all slots in this process and
    ``workers=W > 0`` spreads them over W processes (see
    :class:`~bc_lightning.envs_workers.ParallelAtariVecEnv`), so that the emulators use every core
    while the player's forward pass runs here.
    """
    if resolve_backend(game, backend) == "ale_vector":
        return LanedAtariVecEnv(game, n_envs, rules, lanes=2, threads=max(1, workers // 2))
    workers = min(workers, n_envs)
    if workers <= 0:
        return AtariVecEnv(game, n_envs, rules)
    return ParallelAtariVecEnv(game, n_envs, rules, workers=workers)
