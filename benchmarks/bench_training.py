"""Our Lightning training step against a plain PyTorch loop on the same model, data and batch size.

    python benchmarks/bench_training.py [--steps 60] [--models cnn,combined]

Both loops read the same DataModule (real Breakout stacks, batch 32) and run the same loss
(``model._losses``) with the same Adam. "Lightning" is a bare Trainer; "app" is the Trainer
exactly as ``python -m bc_lightning.train`` builds it, from ``conf/`` (TensorBoard logger,
checkpoint, LR monitor, progress bar and NaN guard callbacks, deterministic mode), with only the
end-of-fit Algorithm-1 evaluation left out. Also prints the loader's own ceiling, to show that
data loading is not the bottleneck.

    BENCH_THREADS=1 python benchmarks/bench_training.py --precision bf16-mixed
"""

from __future__ import annotations

import argparse
import os
import tempfile

import lightning as L
import torch
from common import Timer

from bc_lightning.data.datamodule import AtariDataModule
from bc_lightning.data.dataset_builder import ensure_dataset
from bc_lightning.data.protocol import Protocol
from bc_lightning.models import MODELS
from bc_lightning.players import load_embedded


def plain_loop(model, loader, steps: int, bf16: bool = False) -> float:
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
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                loss, _, _ = model._losses(batch)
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


def lightning_loop(model, dm, steps: int, warmup: int, precision: str) -> float:
    clock = _Clock(warmup)
    trainer = L.Trainer(max_steps=steps + warmup, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        limit_val_batches=0, callbacks=[clock], accelerator="cpu", enable_model_summary=False,
                        precision=precision)
    trainer.fit(model, datamodule=dm)
    return steps * 32 / clock.s


def app_loop(model, dm, steps: int, warmup: int, precision: str, out: str, extra: tuple[str, ...] = ()) -> float:
    """The Trainer, callbacks and logger that the train command instantiates from conf/."""
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from bc_lightning import conf_dir

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=[f"paths.output_dir={out}", "callbacks.algorithm1=null",
                                          f"trainer.precision={precision}", "trainer.accelerator=cpu", *extra])
    clock = _Clock(warmup)
    callbacks = [instantiate(c) for c in cfg.callbacks.values() if c is not None and "_target_" in c]
    trainer = instantiate(cfg.trainer, callbacks=[*callbacks, clock], logger=instantiate(cfg.logger),
                          max_steps=steps + warmup, limit_val_batches=0)
    trainer.fit(model, datamodule=dm)
    return steps * 32 / clock.s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--models", default="cnn,combined")
    ap.add_argument("--app-overrides", default="", help="comma-separated Hydra overrides for the app loop (A/B)")
    ap.add_argument("--precision", default="32-true", help="32-true or bf16-mixed (autocast, as the GPU config)")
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
            bf16 = a.precision.startswith("bf16")
            plain_loop(m1, loader, 5, bf16)  # warm the allocator and kernels
            p = plain_loop(m1, loader, a.steps, bf16)
            torch.manual_seed(0)
            lt = lightning_loop(MODELS[name](n_actions=4, game="Breakout"), dm, a.steps, 5, a.precision)
            torch.manual_seed(0)
            extra = tuple(x for x in a.app_overrides.split(",") if x)
            app = app_loop(MODELS[name](n_actions=4, game="Breakout"), dm, a.steps, 5, a.precision, tmp, extra)
            print(f"{name:9s} {a.precision}: plain PyTorch {p:6.0f} samples/s | Lightning {lt:6.0f} "
                  f"({lt / p:.3f}x plain) | app {app:6.0f} ({app / p:.3f}x plain)")


if __name__ == "__main__":
    main()
