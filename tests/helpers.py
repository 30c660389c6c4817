"""Test-only helpers that run inside training subprocesses."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import lightning as L


class RecordBatches(L.Callback):
    """Writes the sha1 of every training batch's observations, per rank, to ``<dirpath>/rank<r>.json``."""

    def __init__(self, dirpath: str) -> None:
        self.dirpath = Path(dirpath)
        self.hashes: list[str] = []

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx: int) -> None:
        self.hashes.append(hashlib.sha1(batch[0].cpu().numpy().tobytes()).hexdigest())

    def on_train_end(self, trainer, pl_module) -> None:
        self.dirpath.mkdir(parents=True, exist_ok=True)
        rank = trainer.global_rank
        (self.dirpath / f"rank{rank}.json").write_text(json.dumps({"pid": os.getpid(), "hashes": self.hashes}))
