"""The training data of a run, from its config, in a DataModule: the configured player's dataset
(got from the cache or generated), or play recorded elsewhere (``data.source=dataset|minari``)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from bc_lightning.data.datamodule import AtariDataModule, split_trajectories
from bc_lightning.data.dataset_builder import ensure_dataset, summarize
from bc_lightning.data.protocol import Protocol
from bc_lightning.data.store import DatasetReader
from bc_lightning.data.targets import Targets


def trajectories_needed(protocol, split_cfg, train_trajectories: int | None) -> int:
    """Trajectories the dataset must hold: the protocol's, plus extra ones when the requested
    training-set size exceeds the training pool of the base split (Fig. 3)."""
    base = protocol.trajectories
    if train_trajectories is None:
        return base
    pseudo = [{"index": s.index, "random_actions": s.random_actions} for s in protocol.specs(base)]
    pool, _ = split_trajectories(pseudo, base=base, val_fraction=split_cfg.val_fraction, seed=split_cfg.seed)
    return base + max(0, int(train_trajectories) - len(pool))


def is_recorded_source(cfg: DictConfig) -> bool:
    """Whether the run learns from play recorded elsewhere (no live player: no Algorithm 1)."""
    return str(cfg.data.get("source") or "play") != "play"


def recorded_dataset_dir(cfg: DictConfig) -> Path:
    """The project-format folder of ``data.source=dataset|minari``; a Minari dataset is converted
    into the cache the first time (:func:`~bc_lightning.data.minari_import.import_minari`)."""
    d = cfg.data
    if str(d.source) == "minari":
        from bc_lightning.data.minari_import import import_minari

        return import_minari(str(d.minari_id), d.cache_root, game=str(cfg.game.name))
    return Path(str(d.dataset_dir)).expanduser()


def configured_datamodule(cfg: DictConfig, reader: DatasetReader, *, base: int, split_by: str = "start") -> AtariDataModule:
    """The DataModule over ``reader`` with the config's split and loader settings (``data.*``)."""
    d = cfg.data
    return AtariDataModule(reader, base_trajectories=base, val_fraction=d.split.val_fraction, split_seed=d.split.seed,
                           train_trajectories=d.train_trajectories, batch_size=d.batch_size,
                           num_workers=d.num_workers, pin_memory=d.pin_memory, shuffle_seed=d.shuffle_seed,
                           split_by=split_by, targets=Targets.of(d.get("targets")))


def recorded_datamodule(cfg: DictConfig) -> tuple[AtariDataModule, dict]:
    """The DataModule of recorded play, split by its records' ``group`` (a trial) where they have
    one, else by trajectory as generated data is; returns ``(dm, info)``."""
    d = cfg.data
    root = recorded_dataset_dir(cfg)
    reader = DatasetReader(root, game=str(cfg.game.name), verify=d.verify)
    grouped = bool(reader.records) and all("group" in r for r in reader.records)
    dm = configured_datamodule(cfg, reader, base=len(reader), split_by="group" if grouped else "start")
    info = {"dataset_dir": str(root.absolute()), "summary": summarize(reader.records), "generated": False,
            "generated_steps": 0, "wall_time_s": 0.0,
            "source": reader.manifest["source"] if reader.recorded else {"format": "bc_lightning"}}
    return dm, info


def build_datamodule(cfg: DictConfig, player):
    """Get or generate the configured dataset and wrap it in the DataModule; returns (dm, info).
    ``player`` is None for recorded play (:func:`recorded_datamodule`)."""
    if is_recorded_source(cfg):
        return recorded_datamodule(cfg)
    d = cfg.data
    protocol = Protocol.from_config(d.protocol)
    need = trajectories_needed(protocol, d.split, d.train_trajectories)
    reader, info = ensure_dataset(cfg.game.name, player, protocol, d.cache_root, n_envs=d.n_envs,
                                  workers=d.workers, env_backend=d.env_backend,
                                  trajectories=need, verify=d.verify)
    return configured_datamodule(cfg, reader, base=protocol.trajectories), info
