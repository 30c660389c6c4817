"""Small helpers shared across packages."""

from __future__ import annotations

import hashlib
from pathlib import Path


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
