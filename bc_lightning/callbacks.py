"""Small Lightning callbacks shared by the training app."""

from __future__ import annotations

import math

import lightning as L
import torch


class FiniteLossGuard(L.Callback):
    """Stop training at the first NaN or Inf loss, naming the step, instead of training on garbage."""

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int) -> None:
        loss = outputs.get("loss") if isinstance(outputs, dict) else outputs
        if loss is None:
            loss = trainer.callback_metrics.get("train/loss")
        if isinstance(loss, torch.Tensor) and not torch.isfinite(loss).all():
            raise FloatingPointError(
                f"non-finite loss {loss.item()} at epoch {trainer.current_epoch}, step {trainer.global_step}; "
                "lower the learning rate or check the data. The last good checkpoint is kept."
            )
        if isinstance(loss, float) and not math.isfinite(loss):
            raise FloatingPointError(f"non-finite loss {loss} at step {trainer.global_step}")
