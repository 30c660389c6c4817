"""Lightning checkpoints read as weights only: a checkpoint that would run code is refused.

Every checkpoint load in the project (imitators for ``evaluate`` and ``synthesize``, the training
resume ``trainer.fit(ckpt_path=...)``) passes ``weights_only=True``; :func:`check_checkpoint`
reads the file first so a bad one fails early with one line naming it.
"""

from __future__ import annotations

import pickle
import re
import zipfile
from pathlib import Path

import torch

from bc_lightning.utils import not_a_file


class CheckpointLoadError(ValueError):
    """A checkpoint is missing, corrupt, or carries code."""


def load_checkpoint(path: str | Path) -> dict:
    """``torch.load(path, weights_only=True)`` on the CPU, with errors that name the file.

    Raises CheckpointLoadError; its message never suggests loading the file unsafely.
    """
    path = Path(path)
    if why := not_a_file(path):
        raise CheckpointLoadError(f"Checkpoint {path}: {why}. Give the path of a .ckpt file.")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        found = re.search(r"unsupported (?:global:? )?GLOBAL ([\w.]+)", str(e), re.IGNORECASE)
        if found or zipfile.is_zipfile(path):
            what = f" (it references {found.group(1)})" if found else ""
            raise CheckpointLoadError(
                f"Checkpoint {path} carries code{what}: it is not a plain weights checkpoint, so it is refused. "
                "Use a checkpoint written by bc_lightning's training."
            ) from None
        raise CheckpointLoadError(f"Checkpoint {path} is corrupt or not a torch checkpoint.") from None
    except (RuntimeError, EOFError, OSError, ValueError) as e:
        raise CheckpointLoadError(f"Checkpoint {path} is corrupt or not a torch checkpoint "
                                  f"({type(e).__name__}).") from None
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise CheckpointLoadError(f"Checkpoint {path} is not a Lightning checkpoint (no state_dict).")
    return ckpt


def check_checkpoint(path: str | Path | None) -> None:
    """Fail early (before data or training) when ``path`` is given and is not a safe checkpoint."""
    if path:
        load_checkpoint(path)
