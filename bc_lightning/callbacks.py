"""Small Lightning callbacks shared by the training app."""

from __future__ import annotations

import logging
import math
import random
import signal
import threading
import time
from pathlib import Path

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import ModelCheckpoint, RichProgressBar

from bc_lightning.progress import clock_text

log = logging.getLogger(__name__)


class FiniteLossGuard(L.Callback):
    """Stop training at the first NaN or Inf loss, naming the step, instead of training on garbage."""

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int) -> None:
        loss = outputs.get("loss") if isinstance(outputs, dict) else outputs
        if loss is None:
            loss = trainer.callback_metrics.get("train/loss")
        if isinstance(loss, torch.Tensor) and not torch.isfinite(loss).all():
            loss = loss.item()
        if isinstance(loss, float) and not math.isfinite(loss):
            raise FloatingPointError(
                f"non-finite loss {loss} at epoch {trainer.current_epoch}, step {trainer.global_step}; "
                f"lower the learning rate or check the data. {_kept_checkpoint(trainer)}"
            )


def _kept_checkpoint(trainer: L.Trainer) -> str:
    """What a diverged run leaves to resume from: the checkpoint file that exists, or that none does."""
    paths = []
    for cb in trainer.checkpoint_callbacks:
        paths += [getattr(cb, "last_model_path", ""), getattr(cb, "best_model_path", "")]
    existing = sorted({p for p in paths if p and Path(p).is_file()})
    if not existing:
        return "No checkpoint was written before it."
    return f"The last good checkpoint is kept: {existing[0]}."


class TrainingInterrupted(Exception):
    """Training stopped on SIGINT/SIGTERM after saving a resumable checkpoint."""

    def __init__(self, signum: int, ckpt: str, epoch: int, step: int) -> None:
        self.signum, self.ckpt, self.epoch, self.step = signum, ckpt, epoch, step
        super().__init__(f"interrupted by {signal.Signals(signum).name} at epoch {epoch}, step {step}; "
                         f"saved {ckpt}")


def _rng_states() -> dict:
    """The global RNG states as tensors and ints only (checkpoints load with weights_only)."""
    name, keys, pos, has_gauss, gauss = np.random.get_state()
    out = {"torch": torch.get_rng_state(), "numpy": [torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, gauss],
           "python": list(random.getstate()[1]) + [random.getstate()[2]]}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        out["cuda"] = torch.cuda.get_rng_state_all()
    return out


def _set_rng_states(s: dict) -> None:
    torch.set_rng_state(s["torch"])
    keys, pos, has_gauss, gauss = s["numpy"]
    np.random.set_state(("MT19937", keys.numpy().astype(np.uint32), int(pos), int(has_gauss), float(gauss)))
    py = s["python"]
    random.setstate((3, tuple(int(v) for v in py[:-1]), py[-1]))
    if "cuda" in s and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(s["cuda"])


class ResumeState(L.Callback):
    """What a checkpoint needs beyond Lightning's own state to resume exactly, and a safe Ctrl-C.

    - The global RNG states (the VAEs sample z from torch's), saved in every checkpoint and
      restored when training starts, so a resumed run draws the same noise as an uninterrupted
      one. (The training loader's position within the epoch is the DataModule's part.)
    - The wall time of earlier segments, so ``results.json`` counts every segment.
    - SIGINT/SIGTERM during training: the batch in progress finishes, ``last.ckpt`` is saved at
      that batch boundary (a save in the middle of a step could not resume exactly) and
      :class:`TrainingInterrupted` ends the run. A second Ctrl-C stops at once. Outside training
      (data generation, the final Algorithm-1 evaluation) signals keep their default behaviour:
      the final ``last.ckpt`` already holds the trained model, and resuming re-runs only the
      evaluation.

    Args:
        dirpath: the checkpoints folder (``last.ckpt`` is written there on interrupt).
        started_at: ``time.time()`` when the command started, for the wall-time count.
    """

    def __init__(self, dirpath: str | Path, started_at: float | None = None) -> None:
        self.dirpath = Path(dirpath)
        self.started_at = time.time() if started_at is None else started_at
        self.previous_wall_s = 0.0
        self.segments = 1
        self._rng: dict | None = None
        self._signal: int | None = None
        self._handlers: dict[int, object] = {}

    # -------------------------------------------------------------------------- state
    @property
    def wall_time_s(self) -> float:
        """Seconds spent in this run over all its segments, up to now."""
        return self.previous_wall_s + time.time() - self.started_at

    def state_dict(self) -> dict:
        return {"rng": _rng_states(), "wall_time_s": self.wall_time_s, "segments": self.segments}

    def load_state_dict(self, state: dict) -> None:
        self._rng = state.get("rng")
        self.previous_wall_s = float(state.get("wall_time_s", 0.0))
        self.segments = int(state.get("segments", 1)) + 1

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._rng is not None:
            # Restored here, after the loaders and optimisers are set up, just before the first
            # batch: the same point in the RNG stream where the checkpoint was saved.
            _set_rng_states(self._rng)
            self._rng = None
        self._install()

    # ------------------------------------------------------------------------ signals
    def _install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._handlers[sig] = signal.getsignal(sig)
            signal.signal(sig, self._on_signal)

    def _restore(self) -> None:
        for sig, handler in self._handlers.items():
            signal.signal(sig, handler)
        self._handlers = {}

    def _on_signal(self, signum: int, frame) -> None:
        if self._signal is not None:
            self._restore()
            raise KeyboardInterrupt
        self._signal = signum
        log.warning("%s received: saving a checkpoint after the current batch (press Ctrl-C again to stop "
                    "at once, losing the work since the last checkpoint)", signal.Signals(signum).name)

    def _stop(self, trainer: L.Trainer) -> None:
        signum, self._signal = self._signal, None
        path = self.dirpath / "last.ckpt"
        if trainer.global_step > 0:
            trainer.save_checkpoint(path)
        self._restore()
        raise TrainingInterrupted(signum, str(path), trainer.current_epoch, trainer.global_step)

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int) -> None:
        if self._signal is not None:
            self._stop(trainer)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        # The final epoch's checkpoint is written: a signal during its validation stops here.
        if self._signal is not None:
            signum, self._signal = self._signal, None
            self._restore()
            raise TrainingInterrupted(signum, str(self.dirpath / "last.ckpt"), trainer.current_epoch, trainer.global_step)
        self._restore()

    def on_exception(self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException) -> None:
        self._restore()


class RunProgressBar(RichProgressBar):
    """Lightning's rich bar, counting epochs from 1 (a one-epoch run reads ``Epoch 1/1``, not
    ``Epoch 0/0``) and, from the second epoch on, with the ETA of all the epochs left."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._epoch_started: dict[int, float] = {}

    def on_train_epoch_start(self, trainer, pl_module) -> None:
        self._epoch_started.setdefault(trainer.current_epoch, time.monotonic())
        super().on_train_epoch_start(trainer, pl_module)

    def _get_train_description(self, current_epoch: int) -> str:
        total = self.trainer.max_epochs
        text = f"Epoch {current_epoch + 1}" + (f"/{total}" if total is not None and total > 0 else "")
        done = sorted(e for e in self._epoch_started if e < current_epoch)
        if total and done and current_epoch in self._epoch_started:
            # Seconds per epoch from the epochs of this segment, times the epochs left (this one included).
            per_epoch = (self._epoch_started[current_epoch] - self._epoch_started[done[0]]) / (current_epoch - done[0])
            left = per_epoch * (total - current_epoch) - (time.monotonic() - self._epoch_started[current_epoch])
            text += f" (training ETA {clock_text(max(left, 0.0))})"
        if len(self.validation_description) > len(text):
            text = f"{text:{len(self.validation_description)}}"
        return text


class TimedCheckpoint(ModelCheckpoint):
    """``ModelCheckpoint(train_time_interval=...)`` that says when it saved.

    Configured to overwrite ``last.ckpt`` every few minutes within an epoch, so that a crash or
    a kill loses at most that much training; ``ckpt_path=last`` resumes from it at the batch
    where it was saved.
    """

    def _save_checkpoint(self, trainer: L.Trainer, filepath: str) -> None:
        super()._save_checkpoint(trainer, filepath)
        log.info("saved %s (epoch %d, step %d)", filepath, trainer.current_epoch, trainer.global_step)


class SyntheticFrames(L.Callback):
    """At the end of training, a VAE imitator's synthetic frames (a small Fig. 4) in TensorBoard
    (``synthetic/frames``) and as ``synthetic_frames.png`` in the run folder. Does nothing for
    the CNN. The full figure comes from ``python -m bc_lightning.synthesize``.

    Args:
        samples: latents drawn from N(mu, Sigma) of the validation set's latent means.
        top_k: stacks shown per action group.
        output_dir: where the PNG goes (default: the trainer's root).
    """

    def __init__(self, samples: int = 200, top_k: int = 2, output_dir: str | None = None) -> None:
        self.samples, self.top_k, self.output_dir = samples, top_k, output_dir

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.is_global_zero or not hasattr(pl_module, "decoder") or trainer.datamodule is None:
            return
        from bc_lightning.games import action_labels
        from bc_lightning.models.latent import synthetic_frames_figure

        path = Path(self.output_dir or trainer.default_root_dir) / "synthetic_frames.png"
        was_training = pl_module.training
        fig = synthetic_frames_figure(pl_module, trainer.datamodule.val_dataloader(), action_labels(pl_module.hparams["game"]),
                                      path, samples=self.samples, top_k=self.top_k)
        pl_module.train(was_training)
        for lg in trainer.loggers:
            exp = getattr(lg, "experiment", None)
            if hasattr(exp, "add_figure"):
                exp.add_figure("synthetic/frames", fig, global_step=trainer.global_step)
        log.info("synthetic frames: %s", path)
