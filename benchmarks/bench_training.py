"""Our Lightning training step against a plain PyTorch loop on the same model, data and batch size.

    python benchmarks/bench_training.py [--steps 60] [--models cnn,combined]

Both loops read the same DataModule (real Breakout stacks, batch 32) and run the same loss
(``model._losses``) with the same Adam. Also prints the loader's own ceiling, to show that
data loading is not the bottleneck.
"""

from __future__ import annotations

import argparse
import os
import tempfile

import lightning as L
import torch
from common import Timer

from bc_lightning.data.datamodule import AtariDataModule
from bc_lightning.data.generate import ensure_dataset
from bc_lightning.data.protocol import Protocol
from bc_lightning.models import MODELS
from bc_lightning.players import load_embedded


def plain_loop(model, loader, steps: int) -> float:
    opt = torch.optim.Adam(model.parameters(), lr=1e-4, eps=1e-7)
    model.train()
    it = iter(loader)
    done = 0
    with Timer() as t:
        while done < steps:
            try:
                batch = next(it)
            except StopIteration:
                it = iter(loader)
                batch = next(it)
            loss, _, _ = model._losses(batch)  # noqa: SLF001 - the very loss Lightning runs
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            done += 1
    return steps * 32 / t.s


class _Clock(L.Callback):
    def __init__(self, warmup: int) -> None:
        self.warmup, self.t = warmup, None
        import time

        self._time = time.perf_counter

    def on_train_batch_start(self, trainer, *a) -> None:
        if trainer.global_step == self.warmup:
            self.t = self._time()

    def on_train_end(self, trainer, *a) -> None:
        self.s = self._time() - self.t


def lightning_loop(model, dm, steps: int, warmup: int) -> float:
    clock = _Clock(warmup)
    trainer = L.Trainer(max_steps=steps + warmup, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        limit_val_batches=0, callbacks=[clock], accelerator="cpu", enable_model_summary=False)
    trainer.fit(model, datamodule=dm)
    return steps * 32 / clock.s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--models", default="cnn,combined")
    a = ap.parse_args()
    torch.set_num_threads(int(os.environ.get("BENCH_THREADS", "2")))
    with tempfile.TemporaryDirectory() as tmp:
        reader, _ = ensure_dataset("Breakout", load_embedded("Breakout"), Protocol(trajectories=18), tmp, n_envs=9)
        dm = AtariDataModule(reader, base_trajectories=18)
        loader = dm.train_dataloader()
        with Timer() as t:
            n = sum(len(b[0]) for b, _ in zip(loader, range(200)))
        print(f"loader ceiling: {n / t.s:8.0f} samples/s (batch 32, batched gather, 0 workers)")
        for name in a.models.split(","):
            torch.manual_seed(0)
            m1 = MODELS[name](n_actions=4, game="Breakout")
            plain_loop(m1, loader, 5)  # warm the allocator and kernels
            p = plain_loop(m1, loader, a.steps)
            torch.manual_seed(0)
            m2 = MODELS[name](n_actions=4, game="Breakout")
            lt = lightning_loop(m2, dm, a.steps, warmup=5)
            print(f"{name:9s} plain PyTorch {p:7.0f} samples/s | Lightning {lt:7.0f} samples/s | "
                  f"Lightning/plain = {lt / p:.3f}")


if __name__ == "__main__":
    main()
