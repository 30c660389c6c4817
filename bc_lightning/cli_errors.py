"""Expected user errors end a command with one line on stderr and exit code 2 (no traceback).

Set ``HYDRA_FULL_ERROR=1`` for the full traceback.
"""

from __future__ import annotations

import functools
import os
import sys


def _user_error(exc: BaseException) -> BaseException | None:
    from bc_lightning.checkpoint_io import CheckpointLoadError
    from bc_lightning.players.base import PlayerLoadError

    seen = exc
    while seen is not None:  # Hydra's instantiate wraps the loader's error
        if isinstance(seen, (PlayerLoadError, CheckpointLoadError)):
            return seen
        seen = seen.__cause__
    return None


def exit_on_user_error(fn):
    """Wrap a Hydra task function: a player or checkpoint error exits 2 with its message."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as e:
            cause = _user_error(e)
            if cause is None or os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            sys.stderr.write(f"Error: {cause}\n")
            sys.exit(2)

    return wrapper
