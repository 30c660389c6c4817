"""The Separate VAE/Predictor: the paper's two-stage baseline in one Trainer run (SPEC section 4).

Stage 1 (epochs ``0 .. vae_epochs - 1``) trains the VAE on reconstruction + KL + L2 only.
Stage 2 (the next ``predictor_epochs`` epochs) freezes the encoder and trains the predictor on
the sampled z of each batch with cross-entropy + L2. The stage follows from
``current_epoch`` alone, so a run resumed from any checkpoint continues in the right stage; the
two optimisers and their schedules are ordinary Lightning optimiser/scheduler state and are
restored with it.
"""

from __future__ import annotations

import itertools
import logging
import math
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback
from torch import Tensor

from bc_lightning.models.imitator_module import Batch, CosineToZero, VAEImitatorModule, make_adam, prediction_target
from bc_lightning.models.blocks import kernel_l2, sample_z
from bc_lightning.models.losses import kl_divergence, prediction_loss, recon_bce

log = logging.getLogger(__name__)


class SeparateVAE(VAEImitatorModule):
    """VAE first, then a predictor on the frozen encoder, with manual optimisation.

    Two Adam optimisers (encoder + decoder; predictor), each with a cosine decay to 0 over its
    own stage's steps (``stage epochs * trainer.num_training_batches``). The trainer's
    ``max_epochs`` must be ``vae_epochs + predictor_epochs``.

    Logs ``train/stage`` and ``{train,val}/loss``, ``loss_recon``, ``loss_kl``, ``loss_pred``,
    ``loss_l2``, ``acc``. ``loss`` and ``loss_l2`` are the current stage's objective and its
    weighted L2 term: ``recon + kl + vae_l2 * L2(encoder, decoder)`` in stage 1,
    ``CE + pred_l2 * L2(predictor)`` in stage 2. In training, stage 1 logs recon/kl and stage 2
    logs pred; validation logs recon, kl and pred in both stages.

    Args:
        n_actions: size of the game's minimal action set.
        game: game name, for example ``"Breakout"``.
        latent_dim: size of z.
        vae_lr, vae_l2: stage-1 initial learning rate and L2 weight.
        pred_lr, pred_l2: stage-2 initial learning rate and L2 weight.
        vae_epochs, predictor_epochs: epochs of each stage (each at least 1).
        predict_from_mean: predict actions from z_mean instead of a sampled z at inference.
    """

    MODEL_NAME = "separate"

    def __init__(
        self,
        n_actions: int,
        game: str,
        latent_dim: int = 32,
        vae_lr: float = 1e-4,
        vae_l2: float = 1e-6,
        pred_lr: float = 1e-2,
        pred_l2: float = 1e-6,
        vae_epochs: int = 20,
        predictor_epochs: int = 20,
        predict_from_mean: bool = False,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        if vae_epochs < 1 or predictor_epochs < 1:
            raise ValueError(
                f"both stages need at least one epoch, got vae_epochs={vae_epochs}, "
                f"predictor_epochs={predictor_epochs}"
            )
        self._init_common()
        self._build_vae(latent_dim)
        self.automatic_optimization = False

    @property
    def stage(self) -> int:
        """1 while ``current_epoch < vae_epochs`` (VAE), else 2 (predictor)."""
        return 1 if self.current_epoch < self.hparams["vae_epochs"] else 2

    @property
    def total_epochs(self) -> int:
        return self.hparams["vae_epochs"] + self.hparams["predictor_epochs"]

    def on_fit_start(self) -> None:
        max_epochs = self.trainer.max_epochs
        if self.trainer.fast_dev_run:
            # Lightning's fast_dev_run forces one epoch of one batch: a smoke test of stage 1.
            log.info("fast_dev_run: SeparateVAE runs one batch of stage 1 only")
        elif max_epochs != self.total_epochs:
            raise ValueError(
                f"SeparateVAE trains {self.hparams['vae_epochs']} VAE epochs then "
                f"{self.hparams['predictor_epochs']} predictor epochs, so the trainer's max_epochs must be "
                f"{self.total_epochs}, but it is {max_epochs}"
            )
        log.info("SeparateVAE starts at epoch %d, stage %d", self.current_epoch, self.stage)

    def configure_optimizers(self):
        """Two Adams, each with a cosine-to-zero schedule over its own stage's steps."""
        # Reading estimated_stepping_batches makes the trainer load the train dataloader, after
        # which num_training_batches (with limit_train_batches applied) is known.
        _ = self.trainer.estimated_stepping_batches
        per_epoch = self.trainer.num_training_batches
        if not math.isfinite(per_epoch) or per_epoch < 1:
            raise ValueError(f"SeparateVAE needs a sized train dataloader, got {per_epoch} batches per epoch")
        # Manual optimisation steps once per batch; Lightning itself refuses accumulate_grad_batches > 1.
        hp = self.hparams
        opt_vae = make_adam(itertools.chain(self.encoder.parameters(), self.decoder.parameters()), hp["vae_lr"])
        opt_pred = make_adam(self.predictor.parameters(), hp["pred_lr"])
        sch_vae = torch.optim.lr_scheduler.LambdaLR(opt_vae, CosineToZero(hp["vae_epochs"] * int(per_epoch)))
        sch_pred = torch.optim.lr_scheduler.LambdaLR(opt_pred, CosineToZero(hp["predictor_epochs"] * int(per_epoch)))
        return [opt_vae, opt_pred], [sch_vae, sch_pred]

    def on_train_epoch_start(self) -> None:
        if self.stage == 2:
            # Drop the VAE's last stage-1 gradients: nothing reads them in stage 2.
            self.encoder.zero_grad(set_to_none=True)
            self.decoder.zero_grad(set_to_none=True)

    def training_step(self, batch: Batch, batch_idx: int) -> Tensor:
        obs, y = batch[0], batch[1]
        x = self.scale(obs)
        opt_vae, opt_pred = self.optimizers()
        sch_vae, sch_pred = self.lr_schedulers()
        hp = self.hparams
        if self.stage == 1:
            mean, logvar, z, recon_logits = self.vae_pass(x)
            rec = recon_bce(recon_logits, x)
            kl = kl_divergence(mean, logvar)
            l2 = hp["vae_l2"] * kernel_l2(self.encoder, self.decoder)
            loss = rec + kl + l2
            opt_vae.zero_grad()
            self.manual_backward(loss)
            opt_vae.step()
            sch_vae.step()
            with torch.no_grad():
                logits = self.predictor(z)  # untrained in stage 1; logged so train/acc always exists
            parts = {"recon": rec, "kl": kl, "l2": l2}
        else:
            # Frozen encoder: no graph through it, and its optimiser is never stepped again.
            with torch.no_grad():
                mean, logvar = self.encoder(x)
                z = sample_z(mean, logvar)
            logits = self.predictor(z)
            ce = prediction_loss(logits, prediction_target(batch))
            l2 = hp["pred_l2"] * kernel_l2(self.predictor)
            loss = ce + l2
            opt_pred.zero_grad()
            self.manual_backward(loss)
            opt_pred.step()
            sch_pred.step()
            parts = {"pred": ce, "l2": l2}
        self.log("train/stage", float(self.stage), on_step=True, on_epoch=False, sync_dist=True, batch_size=y.shape[0])
        self._log_metrics("train", loss, parts, logits, y)
        return loss.detach()

    def validation_step(self, batch: Batch, batch_idx: int) -> Tensor:
        obs, y = batch[0], batch[1]
        x = self.scale(obs)
        hp = self.hparams
        mean, logvar, z, recon_logits = self.vae_pass(x)
        logits = self.predictor(z)
        rec = recon_bce(recon_logits, x)
        kl = kl_divergence(mean, logvar)
        ce = prediction_loss(logits, prediction_target(batch))
        if self.stage == 1:
            l2 = hp["vae_l2"] * kernel_l2(self.encoder, self.decoder)
            loss = rec + kl + l2
        else:
            l2 = hp["pred_l2"] * kernel_l2(self.predictor)
            loss = ce + l2
        self._log_metrics("val", loss, {"recon": rec, "kl": kl, "pred": ce, "l2": l2}, logits, y)
        self._keep_for_grid(batch_idx, x, recon_logits)
        return loss


class StageCheckpoint(Callback):
    """Save a full checkpoint ``stage1_vae.ckpt`` when the SeparateVAE's stage 1 ends.

    With any other imitator it does nothing (and logs a warning once, at setup), so it can sit in
    a callback list shared by all three.

    The run's other checkpoints are overwritten or pruned as training goes on; this one keeps
    the VAE as stage 1 left it. It is a complete, resumable Lightning checkpoint (resuming it
    continues with stage 2).

    Args:
        dirpath: folder for the file. Default: the ``ModelCheckpoint``'s folder, else
            ``<default_root_dir>/checkpoints``.
    """

    FILENAME = "stage1_vae.ckpt"

    def __init__(self, dirpath: str | Path | None = None) -> None:
        self.dirpath = Path(dirpath) if dirpath is not None else None

    def _folder(self, trainer: L.Trainer) -> Path:
        if self.dirpath is not None:
            return self.dirpath
        ckpt = trainer.checkpoint_callback
        if ckpt is not None and getattr(ckpt, "dirpath", None):
            return Path(ckpt.dirpath)
        return Path(trainer.default_root_dir) / "checkpoints"

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if not isinstance(pl_module, SeparateVAE):
            log.debug("StageCheckpoint does nothing for a %s (only SeparateVAE has stages)", type(pl_module).__name__)

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not isinstance(pl_module, SeparateVAE):
            return  # other imitators have a single stage; setup() already said so
        if trainer.current_epoch != pl_module.hparams["vae_epochs"] - 1:
            return
        path = self._folder(trainer) / self.FILENAME
        # Every rank must call save_checkpoint; only rank zero writes.
        trainer.save_checkpoint(path)
        log.info("Stage 1 (VAE) finished at epoch %d; saved %s", trainer.current_epoch, path)
