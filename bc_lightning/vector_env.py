"""The one factory of lockstep environments: in-process, or over emulator worker processes.

The only module that imports both :mod:`bc_lightning.envs` (the in-process ``AtariVecEnv``) and
:mod:`bc_lightning.envs_workers` (``ParallelAtariVecEnv``, which itself runs ``AtariVecEnv``s), so
that neither imports the other's user.
"""

from __future__ import annotations

from bc_lightning.env_rules import PAPER_RULES, EnvRules
from bc_lightning.envs import AtariVecEnv, LockstepEnv
from bc_lightning.envs_workers import ParallelAtariVecEnv


def make_vec_env(
    game: str,
    n_envs: int,
    rules: EnvRules = PAPER_RULES,
    *,
    workers: int = 0,
) -> LockstepEnv:
    """The lockstep env that generation and evaluation use: in-process, or over worker processes.

    ``workers=0`` plays all slots in this process. ``workers=W > 0`` spreads the slots over W
    processes (see :class:`~bc_lightning.envs_workers.ParallelAtariVecEnv`), so that the
    emulators use every core while the player's forward pass runs here. Both give the same
    observations and results bit for bit; only the wall time differs.
    """
    workers = min(workers, n_envs)
    if workers <= 0:
        return AtariVecEnv(game, n_envs, rules)
    return ParallelAtariVecEnv(game, n_envs, rules, workers=workers)
