"""The training data of a run, from its config: the dataset (got from the cache or generated) in a DataModule."""

from __future__ import annotations

from omegaconf import DictConfig

from bc_lightning.data.datamodule import AtariDataModule, split_trajectories
from bc_lightning.data.dataset_builder import ensure_dataset
from bc_lightning.data.protocol import Protocol


def trajectories_needed(protocol, split_cfg, train_trajectories: int | None) -> int:
    """Trajectories the dataset must hold: the protocol's, plus extra ones when the requested
    training-set size exceeds the training pool of the base split (Fig. 3)."""
    base = protocol.trajectories
    if train_trajectories is None:
        return base
    pseudo = [{"index": s.index, "random_actions": s.random_actions} for s in protocol.specs(base)]
    pool, _ = split_trajectories(pseudo, base=base, val_fraction=split_cfg.val_fraction, seed=split_cfg.seed)
    return base + max(0, int(train_trajectories) - len(pool))


def build_datamodule(cfg: DictConfig, player):
    """Get or generate the configured dataset and wrap it in the DataModule; returns (dm, info)."""
    d = cfg.data
    protocol = Protocol.from_config(d.protocol)
    need = trajectories_needed(protocol, d.split, d.train_trajectories)
    reader, info = ensure_dataset(cfg.game.name, player, protocol, d.cache_root, n_envs=d.n_envs,
                                  workers=d.workers,
                                  trajectories=need, verify=d.verify)
    dm = AtariDataModule(
        reader,
        base_trajectories=protocol.trajectories,
        val_fraction=d.split.val_fraction,
        split_seed=d.split.seed,
        train_trajectories=d.train_trajectories,
        batch_size=d.batch_size,
        num_workers=d.num_workers,
        pin_memory=d.pin_memory,
        shuffle_seed=d.shuffle_seed,
    )
    return dm, info
