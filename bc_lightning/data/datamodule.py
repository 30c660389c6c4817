"""The LightningDataModule: trajectory-level split, batched stack gathering, DDP sharding."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler, Sampler

from bc_lightning.data.store import DatasetError, DatasetReader
from bc_lightning.data.targets import Targets

log = logging.getLogger(__name__)


def split_trajectories(
    records: Sequence[dict], *, base: int, val_fraction: float = 0.2, seed: int = 0
) -> tuple[list[int], list[int]]:
    """Split the first ``base`` trajectories 80/20, seeded and stratified by start condition.

    Only the first ``base`` trajectories take part, whatever else the dataset holds, so the
    split and the validation set are the same for every training-set size and cache content.
    Returns ``(training pool, validation)`` as sorted index lists.
    """
    if len(records) < base:
        raise DatasetError(f"the dataset has {len(records)} trajectories, but the split needs {base}.")
    rng = np.random.default_rng(seed)
    by: dict[int, list[int]] = {}
    for r in records[:base]:
        by.setdefault(r["random_actions"], []).append(r["index"])
    train, val = [], []
    for m in sorted(by):
        idx = np.array(by[m])
        rng.shuffle(idx)
        k = int(round(len(idx) * val_fraction))
        if k == 0 or k == len(idx):
            raise DatasetError(
                f"start condition {m} has {len(idx)} trajectories, too few to split {val_fraction:.0%} off; "
                "generate more trajectories (data.protocol.trajectories)."
            )
        val += idx[:k].tolist()
        train += idx[k:].tolist()
    return sorted(train), sorted(val)


def split_groups(records: Sequence[dict], *, val_fraction: float = 0.2, seed: int = 0) -> tuple[list[int], list[int]]:
    """Split recorded play by its records' ``group`` (an Atari-HEAD trial): whole groups are held
    out, seeded, about ``val_fraction`` of them, so the segments of one trial never sit on both
    sides. Returns ``(training, validation)`` as sorted index lists."""
    groups = sorted({str(r["group"]) for r in records})
    k = int(round(len(groups) * val_fraction))
    if k == 0 or k == len(groups):
        raise DatasetError(f"the dataset has {len(groups)} groups (trials), too few to hold {val_fraction:.0%} of "
                           "them out whole; import more trials, or change data.split.val_fraction.")
    held = set(np.random.default_rng(seed).permutation(groups)[:k].tolist())
    train = sorted(r["index"] for r in records if str(r["group"]) not in held)
    val = sorted(r["index"] for r in records if str(r["group"]) in held)
    return train, val


def training_order(records: Sequence[dict], pool: Sequence[int], *, base: int, seed: int = 0) -> list[int]:
    """Every training trajectory in the order training sets take them: a set of ``n`` is the first ``n``.

    First the base split's training ``pool``, each start condition shuffled (seeded) and the
    conditions interleaved so that every prefix keeps the pool's start mix as closely as whole
    numbers allow; then the trajectories beyond ``base`` in index order (generated with the same
    start cycle). Sets of different sizes are therefore nested, and a set of ``n`` does not
    depend on how many trajectories the dataset holds beyond ``max(n - len(pool), 0)`` extra ones.
    """
    rng = np.random.default_rng(seed + 1)
    by: dict[int, list[int]] = {}
    for i in sorted(pool):
        by.setdefault(records[i]["random_actions"], []).append(i)
    queues = {}
    for m in sorted(by):
        idx = np.array(by[m])
        rng.shuffle(idx)
        queues[m] = idx.tolist()
    share = {m: len(q) / len(pool) for m, q in queues.items()} if len(pool) else {}
    taken = dict.fromkeys(queues, 0)
    order: list[int] = []
    for k in range(1, len(pool) + 1):
        # The condition furthest below its share of a k-trajectory set goes next (ties: the
        # smaller random-action count), so every prefix is as close to the mix as it can be.
        m = max((c for c in queues if taken[c] < len(queues[c])), key=lambda c: (k * share[c] - taken[c], -c))
        order.append(queues[m][taken[m]])
        taken[m] += 1
    order += [r["index"] for r in records[base:]]
    return order


class StackDataset(Dataset):
    """Samples (stack, selected action) from a set of trajectories.

    Indexed by a *batch* of sample indices (a ``Sequence[int]``) and returns a whole batch:
    ``(obs uint8 (B, 4, 84, 84), action int64 (B,))``. Batched gathering avoids the per-sample
    collate, which costs more than the read itself.
    """

    def __init__(self, reader: DatasetReader, trajectories: Sequence[int]) -> None:
        self.reader = reader
        self.trajectories = np.asarray(trajectories, np.int64)
        lengths = np.array([reader.records[i]["length"] for i in self.trajectories], np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(lengths)])
        self.actions = np.concatenate(
            [reader.trajectory(int(i)).labels["selected"].astype(np.int64) for i in self.trajectories]
        ) if len(self.trajectories) else np.zeros(0, np.int64)
        self.repeated = np.concatenate(
            [reader.trajectory(int(i)).labels["repeated"] for i in self.trajectories]
        ) if len(self.trajectories) else np.zeros(0, bool)

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def locate(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sample indices -> (trajectory index, step within it)."""
        pos = np.searchsorted(self.offsets, idx, side="right") - 1
        return self.trajectories[pos], idx - self.offsets[pos]

    def __getitem__(self, idx) -> tuple[torch.Tensor, torch.Tensor]:
        idx = np.atleast_1d(np.asarray(idx, np.int64))
        traj, step = self.locate(idx)
        obs = np.empty((len(idx), 4, 84, 84), np.uint8)
        for k, (i, t) in enumerate(zip(traj.tolist(), step.tolist(), strict=True)):
            obs[k] = self.reader.stack(i, t)
        return torch.from_numpy(obs), torch.from_numpy(self.actions[idx])


class DistributionStackDataset:
    """A :class:`StackDataset` whose batches also carry the distribution each selected action was
    drawn from, as the dataset records it (:meth:`DatasetReader.action_distribution`):
    ``(obs uint8 (B, 4, 84, 84), action int64 (B,), distribution float32 (B, A))``. The loaders of
    ``Targets.distribution`` read it; the wrapped set's own batches stay pairs for every other use."""

    def __init__(self, stacks: StackDataset) -> None:
        self.stacks = stacks
        reader, na = stacks.reader, int(stacks.reader.manifest["player"]["n_actions"])
        self.distribution = np.concatenate(
            [reader.action_distribution(int(i)) for i in stacks.trajectories]
        ) if len(stacks.trajectories) else np.zeros((0, na), np.float32)

    def __len__(self) -> int:
        return len(self.stacks)

    def __getitem__(self, idx) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        idx = np.atleast_1d(np.asarray(idx, np.int64))
        obs, action = self.stacks[idx]
        return obs, action, torch.from_numpy(self.distribution[idx])


class BatchIndexSampler(Sampler[list[int]]):
    """Groups the indices of an inner sampler into batches; forwards ``set_epoch`` for DDP shuffling.

    :meth:`resume_at` makes the next pass over the given epoch start after the batches already
    trained, so that a run resumed mid-epoch sees exactly the batches an uninterrupted run would.
    """

    def __init__(self, inner: Sampler[int], batch_size: int, drop_last: bool) -> None:
        self.inner, self.batch_size, self.drop_last = inner, batch_size, drop_last
        self.epoch = 0
        self._resume: tuple[int, int] | None = None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch
        if hasattr(self.inner, "set_epoch"):
            self.inner.set_epoch(epoch)

    def resume_at(self, epoch: int, batches_done: int) -> None:
        """Skip the first ``batches_done`` batches of the next pass if that pass is ``epoch``."""
        self._resume = (int(epoch), int(batches_done))

    def __iter__(self) -> Iterator[list[int]]:
        # Read when the first batch is asked for, after Lightning's set_epoch: a resume saved at the
        # end of an epoch names that epoch, and the next pass (the next epoch) skips nothing.
        skip = 0
        if self._resume is not None:
            epoch, done = self._resume
            self._resume = None
            skip = done if epoch == self.epoch else 0
        if skip:
            log.info("resuming epoch %d at batch %d", self.epoch, skip)
        batch: list[int] = []
        n = 0
        for i in self.inner:
            batch.append(int(i))
            if len(batch) == self.batch_size:
                if n >= skip:
                    yield batch
                n += 1
                batch = []
        if batch and not self.drop_last and n >= skip:
            yield batch

    def __len__(self) -> int:
        n = len(self.inner)
        return n // self.batch_size if self.drop_last else -(-n // self.batch_size)


class _SeededRandomSampler(Sampler[int]):
    """A permutation per epoch from (seed, epoch): reproducible, and the same on resume."""

    def __init__(self, n: int, seed: int) -> None:
        self.n, self.seed, self.epoch = n, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed + self.epoch)
        return iter(torch.randperm(self.n, generator=g).tolist())

    def __len__(self) -> int:
        return self.n


class ResumableLoader(DataLoader):
    """A DataLoader whose position in the epoch is saved in checkpoints and restored on resume.

    ``position`` (set by the DataModule) returns ``(epoch, batches trained in it)`` from the
    trainer's own progress counters, which count trained batches, not batches fetched ahead.
    Lightning stores :meth:`state_dict` in every checkpoint; the DataModule hands it back
    through its own ``load_state_dict`` (Lightning's loader restore runs only if the loader is
    built after the loop state is loaded, which the cosine schedule's step count prevents).
    """

    position = None  # Callable[[], tuple[int, int]] | None

    def state_dict(self) -> dict:
        epoch, done = self.position() if self.position is not None else (0, 0)
        return {"epoch": int(epoch), "batches_done": int(done)}

    def load_state_dict(self, state: dict) -> None:
        self.sampler.resume_at(state["epoch"], state["batches_done"])


class AtariDataModule(L.LightningDataModule):
    """Feeds ``(obs uint8 (B, 4, 84, 84), selected action int64 (B,))`` batches, and with
    ``targets=Targets.distribution`` the recorded distribution of each action as a third element,
    float32 (B, A) (:class:`DistributionStackDataset`), which the imitators then learn instead.

    The split is by trajectory (:func:`split_trajectories`), or for recorded play whose records
    carry a ``group`` (``split_by="group"``) by whole groups (:func:`split_groups`); the training set is the base split's
    training pool, or with ``train_trajectories`` the first that many of :func:`training_order`
    (nested sets for Fig. 3). Trajectories beyond those are never read. Under DDP each rank gets a disjoint shard through a
    ``DistributedSampler``; ranks read their own samples and never load the dataset into memory.
    Set the trainer's ``use_distributed_sampler=False``: this module shards by itself.
    """

    def __init__(
        self,
        reader: DatasetReader,
        *,
        base_trajectories: int = 300,
        val_fraction: float = 0.2,
        split_seed: int = 0,
        train_trajectories: int | None = None,
        batch_size: int = 32,
        num_workers: int = 0,
        pin_memory: bool = False,
        shuffle_seed: int = 0,
        split_by: str = "start",
        targets: Targets | str = Targets.selected,
    ) -> None:
        super().__init__()
        self.reader = reader
        self.targets = Targets.of(targets)
        self.batch_size = batch_size
        self.num_workers = num_workers
        self.pin_memory = pin_memory
        self.shuffle_seed = shuffle_seed
        if split_by == "group":
            pool, self.val_idx = split_groups(reader.records, val_fraction=val_fraction, seed=split_seed)
        else:
            pool, self.val_idx = split_trajectories(reader.records, base=base_trajectories,
                                                    val_fraction=val_fraction, seed=split_seed)
        order = training_order(reader.records, pool, base=base_trajectories, seed=split_seed)
        n = len(pool) if train_trajectories is None else int(train_trajectories)
        if n > len(order):
            raise DatasetError(
                f"data.train_trajectories={train_trajectories} but the dataset has {len(order)} training "
                "trajectories; generate more first (the train command does this automatically)."
            )
        # Exactly the configured trajectories, whatever else the cache folder holds.
        self.train_idx = sorted(order[:n])
        self.train_set = StackDataset(reader, self.train_idx)
        self.val_set = StackDataset(reader, self.val_idx)
        self._resume: dict | None = None

    def _train_position(self) -> tuple[int, int]:
        """(epoch, batches trained in it), from the trainer's progress counters."""
        t = getattr(self, "trainer", None)
        if t is None:
            return 0, 0
        return int(t.current_epoch), int(t.fit_loop.epoch_loop.batch_progress.current.processed)

    def state_dict(self) -> dict:
        """The training loader's position, saved in every checkpoint (see :class:`ResumableLoader`)."""
        epoch, done = self._train_position()
        return {"train_position": {"epoch": epoch, "batches_done": done}}

    def load_state_dict(self, state: dict) -> None:
        self._resume = state.get("train_position")

    def counts(self) -> dict:
        """Trajectories and stacked frames (samples) per split, for results.json and Table III."""
        return {
            "train_trajectories": len(self.train_idx),
            "val_trajectories": len(self.val_idx),
            "train_samples": len(self.train_set),
            "val_samples": len(self.val_set),
        }

    def _world(self) -> tuple[int, int]:
        t = getattr(self, "trainer", None)
        if t is None:
            return 1, 0
        return t.world_size, t.global_rank

    def _loader(self, ds: StackDataset, train: bool) -> DataLoader:
        if self.targets is Targets.distribution:
            ds = DistributionStackDataset(ds)
        world, rank = self._world()
        if world > 1:
            inner: Sampler[int] = DistributedSampler(ds, num_replicas=world, rank=rank, shuffle=train,
                                                     seed=self.shuffle_seed, drop_last=train)
        elif train:
            inner = _SeededRandomSampler(len(ds), self.shuffle_seed)
        else:
            inner = range(len(ds))  # type: ignore[assignment]
        sampler = BatchIndexSampler(inner, self.batch_size, drop_last=False)
        loader = (ResumableLoader if train else DataLoader)(
            ds,
            batch_size=None,
            sampler=sampler,
            num_workers=self.num_workers,
            pin_memory=self.pin_memory,
            persistent_workers=self.num_workers > 0,
            # Its own generator: creating an iterator must not draw from the global RNG, which the
            # VAEs sample z from, or a resumed run would draw different noise.
            generator=torch.Generator().manual_seed(self.shuffle_seed),
        )
        return loader

    def train_dataloader(self) -> DataLoader:
        loader = self._loader(self.train_set, True)
        loader.position = self._train_position
        if self._resume is not None:
            loader.load_state_dict(self._resume)
            self._resume = None
        return loader

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_set, False)
