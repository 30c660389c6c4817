"""Several players' datasets as one: the data of the Combined VAE whose latent space is coloured by player."""

from __future__ import annotations

from collections.abc import Sequence

import lightning as L
import numpy as np
import torch

from bc_lightning.data.datamodule import AtariDataModule, StackDataset
from bc_lightning.data.targets import Targets


class PooledStackDataset:
    """The concatenation of :class:`~bc_lightning.data.datamodule.StackDataset` parts, indexed by a
    batch of sample indices like them: returns ``(obs uint8 (B, 4, 84, 84), action int64 (B,))``."""

    def __init__(self, parts: Sequence[StackDataset]) -> None:
        self.parts = list(parts)
        self.offsets = np.concatenate([[0], np.cumsum([len(p) for p in self.parts])]).astype(np.int64)
        #: int64 (N,): the index of the part (player) each sample comes from.
        self.source = np.repeat(np.arange(len(self.parts)), [len(p) for p in self.parts])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getitem__(self, idx) -> tuple[torch.Tensor, torch.Tensor]:
        idx = np.atleast_1d(np.asarray(idx, np.int64))
        obs = torch.empty((len(idx), 4, 84, 84), dtype=torch.uint8)
        act = torch.empty(len(idx), dtype=torch.int64)
        part = self.source[idx]
        for k in np.unique(part):
            sel = np.flatnonzero(part == k)
            o, a = self.parts[k][idx[sel] - self.offsets[k]]
            obs[sel], act[sel] = o, a
        return obs, act


class PooledDataModule(AtariDataModule):
    """The train and validation splits of several :class:`AtariDataModule` s, pooled; same loaders."""

    def __init__(self, modules: Sequence[AtariDataModule], *, batch_size: int = 32, num_workers: int = 0,
                 pin_memory: bool = False, shuffle_seed: int = 0) -> None:
        L.LightningDataModule.__init__(self)
        self.reader = None
        self.targets = Targets.selected  # the pooled VAE colours its latent space; it learns the selected actions
        self.batch_size, self.num_workers, self.pin_memory, self.shuffle_seed = batch_size, num_workers, pin_memory, shuffle_seed
        self.train_set = PooledStackDataset([m.train_set for m in modules])
        self.val_set = PooledStackDataset([m.val_set for m in modules])
        self.train_idx = [i for m in modules for i in m.train_idx]
        self.val_idx = [i for m in modules for i in m.val_idx]
        self._resume: dict | None = None  # the loader position a resumed fit restores (AtariDataModule's)
