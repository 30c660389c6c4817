"""Small helpers shared across packages."""

from __future__ import annotations

import hashlib
from pathlib import Path

import torch

#: Rows a player's (or an imitator's) forward pass is padded to a multiple of. On the CPU kernels
#: measured, a row's scores are then the same bits whatever the batch's size or the row's place in
#: it (unpadded, a batch of 1 differs from a batch of 16 in the last bits), which the sampled
#: actions and the recorded distributions need. 16 also covers the AVX-512 kernels' blocking.
BATCH_MULTIPLE = 16


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file, read in 4 MB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def not_a_file(path: str | Path) -> str | None:
    """None when ``path`` (``~`` expanded) is a file; else why not, for an error line:
    ``"is a folder, not a file"`` or ``"no such file"``."""
    p = Path(path).expanduser()
    if p.is_file():
        return None
    if p.is_dir():
        return "is a folder, not a file"
    return "no such file"


def padded_rows(fn, *xs: torch.Tensor) -> torch.Tensor:
    """``fn(*xs)`` computed on ``xs`` (same number of rows) padded with zero rows to a multiple of
    :data:`BATCH_MULTIPLE`, so that each row's output does not depend on the batch's size."""
    n = len(xs[0])
    pad = (-n) % BATCH_MULTIPLE
    if pad:
        xs = tuple(torch.cat([x, x.new_zeros((pad, *x.shape[1:]))]) for x in xs)
    return fn(*xs)[:n]
