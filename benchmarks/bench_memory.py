"""Training memory does not grow with dataset size: a synthetic Enduro-sized dataset (~1M steps).

    python benchmarks/bench_memory.py [--steps 1000000] [--batches 400] [--dir /tmp/bc_mem]

Writes a dataset of random frames in our on-disk format (about 7 GB), then trains the CNN on
random batches drawn from the whole of it through the DataModule, and prints the peak resident
memory next to the same run on a 10x smaller dataset.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def write_synthetic(root: Path, steps: int, trajectories: int = 300) -> None:
    from bc_lightning.data.dataset_builder import _manifest
    from bc_lightning.data.protocol import Protocol
    from bc_lightning.data.store import atomic_write_json, write_trajectory
    from bc_lightning.players import RandomPlayer
    from bc_lightning.rollout import Episode

    if (root / "manifest.json").is_file():
        return
    rng = np.random.default_rng(0)
    proto = Protocol(trajectories=trajectories)
    per = steps // trajectories
    records = []
    for spec in proto.specs():
        ep = Episode(spec=spec, prefix=np.zeros((3, 84, 84), np.uint8))
        block = rng.integers(0, 256, (per, 84, 84), dtype=np.uint8)
        ep.frames = list(block)
        ep.selected = rng.integers(0, 9, per).tolist()
        ep.taken = ep.selected
        ep.repeated = [False] * per
        ep.reward = [0.0] * per
        ep.lives = [0] * per
        records.append(write_trajectory(root, ep))
    atomic_write_json(root / "manifest.json", _manifest("Enduro", RandomPlayer(9), proto, records))


def train_and_measure(root: Path, batches: int) -> dict:
    import lightning as L
    import torch

    from bc_lightning.data.datamodule import AtariDataModule
    from bc_lightning.data.store import DatasetReader
    from bc_lightning.models import CNNImitator

    torch.set_num_threads(2)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    dm = AtariDataModule(DatasetReader(root, verify="size"), base_trajectories=300)
    model = CNNImitator(n_actions=9, game="Enduro")
    t0 = time.time()
    L.Trainer(max_steps=batches, logger=False, enable_checkpointing=False, enable_progress_bar=False,
              limit_val_batches=0, accelerator="cpu", enable_model_summary=False).fit(model, datamodule=dm)
    return {"samples": len(dm.train_set), "rss_before_mb": rss0,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "train_s": time.time() - t0}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--batches", type=int, default=400)
    ap.add_argument("--dir", type=Path, default=Path("/tmp/bc_mem"))
    ap.add_argument("--measure", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.measure:  # child process: a clean peak-RSS measurement
        print(json.dumps(train_and_measure(a.measure, a.batches)))
        return
    out = {}
    for steps in (a.steps // 10, a.steps):
        root = a.dir / f"enduro_{steps}"
        t0 = time.time()
        write_synthetic(root, steps)
        disk = sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 1e9
        res = subprocess.run([sys.executable, __file__, "--measure", str(root), "--batches", str(a.batches)],
                             capture_output=True, text=True, check=True)
        out[steps] = json.loads(res.stdout.strip().splitlines()[-1])
        print(f"{steps:>9,} steps ({disk:.1f} GB on disk, written in {time.time() - t0:.0f} s): "
              f"{out[steps]['samples']:,} training samples, peak RSS {out[steps]['peak_rss_mb']:.0f} MB "
              f"(before the data: {out[steps]['rss_before_mb']:.0f} MB), {a.batches} CNN batches in {out[steps]['train_s']:.0f} s")
    small, big = out[a.steps // 10], out[a.steps]
    print(f"peak RSS ratio, 10x the data: {big['peak_rss_mb'] / small['peak_rss_mb']:.2f}x")


if __name__ == "__main__":
    main()
