"""Bytes on disk per training sample, lossless compression options, and loader throughput.

    python benchmarks/bench_storage.py [--game Breakout] [--trajectories 12]

Generates a small real dataset, then measures: our uncompressed format (frames once + labels),
the stacked alternative, zlib and lzma on 64-frame chunks (size and decode speed), and
batches/s of the DataModule's batched gather against the training step's appetite.
"""

from __future__ import annotations

import argparse
import lzma
import tempfile
import zlib
from pathlib import Path

import numpy as np
from common import Timer

from bc_lightning.data.datamodule import StackDataset
from bc_lightning.data.dataset_builder import ensure_dataset
from bc_lightning.data.protocol import Protocol
from bc_lightning.players import load_embedded


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--game", default="Breakout")
    ap.add_argument("--trajectories", type=int, default=12)
    a = ap.parse_args()
    player = load_embedded(a.game)
    with tempfile.TemporaryDirectory() as tmp:
        reader, info = ensure_dataset(a.game, player, Protocol(trajectories=a.trajectories), tmp, n_envs=12)
        steps = info["summary"]["steps"]
        disk = sum(p.stat().st_size for p in Path(reader.root).rglob("*") if p.is_file())
        frames = np.concatenate([np.asarray(reader.frames(i)) for i in range(len(reader))])
        print(f"{a.game}: {len(reader)} trajectories, {steps} samples")
        print(f"  ours, uncompressed: {disk / steps:8.0f} B/sample (frame 7,056 + labels + 3 prefix frames/trajectory)")
        print(f"  stacked samples:    {4 * 7056:8.0f} B/sample")
        chunks = [frames[i:i + 64].tobytes() for i in range(0, len(frames), 64)]
        for name, comp, dec in (("zlib-1", lambda b: zlib.compress(b, 1), zlib.decompress),
                                ("lzma-0", lambda b: lzma.compress(b, preset=0), lzma.decompress)):
            packed = [comp(c) for c in chunks]
            with Timer() as t:
                for p in packed:
                    dec(p)
            size = sum(map(len, packed)) / len(frames)
            print(f"  {name:7s} 64-frame chunks: {size:7.0f} B/frame ({7056 / size:5.1f}x), "
                  f"decode {len(frames) / t.s:9.0f} frames/s")
        ds = StackDataset(reader, list(range(len(reader))))
        rng = np.random.default_rng(0)
        n = 300
        with Timer() as t:
            for _ in range(n):
                ds[rng.integers(0, len(ds), 32)]
        print(f"  batched random gather, uncompressed: {32 * n / t.s:9.0f} samples/s at batch 32")
        reader.close()


if __name__ == "__main__":
    main()
