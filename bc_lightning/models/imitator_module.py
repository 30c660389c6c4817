"""The LightningModule base shared by the three imitators.

Batches are ``(obs, action)``: obs (B, 4, 84, 84) uint8 frame stacks, action (B,) int64 the
player's selected action; with ``data.targets=distribution`` a third element, float32 (B, A), the
distribution the action was drawn from, which the prediction term then learns instead
(:func:`prediction_target`); the accuracy is always that of the selected action.
:meth:`ImitatorModule.scale` is the only place where uint8 becomes float32 in [0, 1]; every
network block receives scaled floats.

Logged metrics (``sync_dist=True``): ``train/loss``, ``train/loss_<part>``, ``train/acc`` each step
and ``val/loss``, ``val/loss_<part>``, ``val/acc`` per validation epoch, where the parts are
``recon``, ``kl``, ``pred``, ``l2`` as the model has them. ``loss_pred`` is the unweighted
cross-entropy (with soft targets, to the recorded distribution: its entropy plus the KL) and
``loss_l2`` the weighted term lambda * sum of squared kernels, so for the Combined VAE
``loss = recon + kl + alpha * pred + l2``.
"""

from __future__ import annotations

import logging
import math
from typing import ClassVar

import lightning as L
import torch
from lightning.pytorch.loggers import TensorBoardLogger
from torch import Tensor
from torchmetrics.classification import MulticlassAccuracy

from bc_lightning.games import GAMES
from bc_lightning.models.blocks import Decoder, Encoder, Predictor, sample_z
from bc_lightning.field_checks import require_float, require_int
from bc_lightning.utils import padded_rows

log = logging.getLogger(__name__)

#: ``(obs, action)`` or ``(obs, action, distribution)``; see the module's docstring.
Batch = tuple[Tensor, ...]


def prediction_target(batch: Batch) -> Tensor:
    """What the prediction term's cross-entropy learns: the batch's recorded distribution, float32
    (B, A), where it carries one, else its selected actions, int64 (B,)."""
    return batch[2] if len(batch) > 2 else batch[1]

ADAM_BETAS = (0.9, 0.999)
#: Keras' Adam epsilon (PyTorch's default is 1e-8).
ADAM_EPS = 1e-7
#: Validation inputs shown beside their reconstructions in TensorBoard.
N_GRID_SAMPLES = 6


class CosineToZero:
    """LR multiplier 0.5 * (1 + cos(pi * min(t, T) / T)) for ``torch.optim.lr_scheduler.LambdaLR``.

    Keras' ``CosineDecay`` with alpha = 0: the learning rate falls from its initial value to 0 over
    ``total_steps`` steps and stays at 0 (no warm restart, unlike ``CosineAnnealingLR`` past
    ``T_max``). A class rather than a lambda so the scheduler's state_dict can be saved.
    """

    def __init__(self, total_steps: int) -> None:
        if total_steps < 1:
            raise ValueError(f"a cosine schedule needs at least one step, got {total_steps}")
        self.total_steps = int(total_steps)

    def __call__(self, step: int) -> float:
        t = min(step, self.total_steps) / self.total_steps
        return 0.5 * (1.0 + math.cos(math.pi * t))


def make_adam(params, lr: float) -> torch.optim.Adam:
    """Adam as in the paper's Keras code: betas 0.9/0.999, eps 1e-7, no weight decay."""
    return torch.optim.Adam(params, lr=lr, betas=ADAM_BETAS, eps=ADAM_EPS)


#: Height in pixels of the grid's header, which names its two halves.
GRID_HEADER_PX = 14


def _header(width: int, labels: list[tuple[int, str]]) -> Tensor:
    """A white strip (GRID_HEADER_PX, width) float in [0, 1] with black text at the given x offsets."""
    from PIL import Image, ImageDraw

    img = Image.new("L", (width, GRID_HEADER_PX), 255)
    draw = ImageDraw.Draw(img)
    for x, text in labels:
        draw.text((x, 1), text, fill=0)
    return torch.tensor(list(img.getdata()), dtype=torch.float32).reshape(GRID_HEADER_PX, width) / 255.0


def make_recon_grid(inputs: Tensor, recons: Tensor, pad: int = 2) -> Tensor:
    """Image grid of inputs beside reconstructions, built with plain torch (no torchvision).

    Args:
        inputs: (N, 4, H, W) float in [0, 1].
        recons: (N, 4, H, W) float in [0, 1].
        pad: white border in pixels between tiles.

    Returns:
        (1, GRID_HEADER_PX + N * (H + pad) + pad, 8 * (W + pad) + pad) float in [0, 1]: a header
        naming the halves ("input", "reconstruction", frames oldest first), then one row per
        sample, its 4 input frames followed by its 4 reconstructed frames.
    """
    n, c, h, w = inputs.shape
    tiles = torch.cat([inputs, recons], dim=1).clamp(0, 1)  # (N, 2C, H, W)
    width = 2 * c * (w + pad) + pad
    grid = torch.ones(n * (h + pad) + pad, width)
    for i in range(n):
        for j in range(2 * c):
            top, left = pad + i * (h + pad), pad + j * (w + pad)
            grid[top : top + h, left : left + w] = tiles[i, j]
    half = c * (w + pad)
    head = _header(width, [(pad + 2, "input (t-3 ... t)"), (half + pad + 2, "reconstruction (t-3 ... t)")])
    return torch.cat([head, grid]).unsqueeze(0)


class ImitatorModule(L.LightningModule):
    """Base of the imitators: input scaling, action prediction, metrics, logging, optimiser.

    Subclasses call ``super().__init__()``, then ``self.save_hyperparameters()`` (so that
    ``Cls.load_from_checkpoint(path)`` rebuilds them without Hydra), then
    :meth:`_init_common`. Their hparams hold ``n_actions``, ``game``, ``model_name`` and plain
    numbers only. They implement :meth:`forward` and, with automatic optimisation,
    :meth:`_losses`.
    """

    MODEL_NAME: ClassVar[str] = ""

    @staticmethod
    def check_kwargs(**hp) -> None:
        """The hyperparameters' ranges, by name (each imitator's are a subset): learning rates > 0,
        weight decays and alpha >= 0, sizes and stage epochs >= 1. The config schema calls it on
        ``model.*`` before anything runs; :meth:`_init_common` calls it again on the model's own."""
        for key, value in hp.items():
            if key.endswith("lr"):
                require_float(key, value, 0.0, lo_open=True, hint=" (a learning rate)")
            elif key.endswith("l2") or key == "alpha":
                require_float(key, value, 0.0)
            elif key in ("latent_dim", "predictor_hidden", "vae_epochs", "predictor_epochs", "n_actions"):
                require_int(key, value, 1)

    def _init_common(self) -> None:
        """Validate the shared hparams, record ``model_name`` and build the accuracy metrics."""
        self.check_kwargs(**{k: v for k, v in self.hparams.items() if k != "game"})
        n_actions, game = self.hparams["n_actions"], self.hparams["game"]
        if not isinstance(n_actions, int) or n_actions < 1:
            raise ValueError(f"n_actions must be a positive int, got {n_actions!r}")
        if game in GAMES and GAMES[game] != n_actions:
            raise ValueError(
                f"{game} has {GAMES[game]} actions, but the {self.MODEL_NAME} model was configured "
                f"with n_actions={n_actions}"
            )
        # A second save_hyperparameters call adds to hparams and hparams_initial, so model_name
        # reaches both the checkpoint and the logger; load_from_checkpoint drops it again because
        # it is not a constructor argument.
        self.save_hyperparameters({"model_name": self.MODEL_NAME})
        self.train_acc = MulticlassAccuracy(num_classes=n_actions, average="micro")
        self.val_acc = MulticlassAccuracy(num_classes=n_actions, average="micro")

    # ----------------------------------------------------------------------------- inference
    @staticmethod
    def scale(obs: Tensor) -> Tensor:
        """THE conversion of observations: uint8 (N, 4, 84, 84) -> float32 in [0, 1].

        Raises TypeError on anything but uint8, so that an already scaled float tensor cannot be
        divided by 255 a second time.
        """
        if obs.dtype != torch.uint8:
            raise TypeError(f"observations must be uint8 frame stacks, got dtype {obs.dtype}")
        return obs.float() / 255.0

    def forward(self, obs: Tensor) -> Tensor:  # pragma: no cover - abstract
        """uint8 (N, 4, 84, 84) -> action logits float (N, n_actions)."""
        raise NotImplementedError

    @property
    def noise_dim(self) -> int:
        """Size of the standard-normal noise one prediction consumes per sample (0: deterministic)."""
        return 0

    def predict_actions(self, obs: Tensor, noise: Tensor | None = None) -> Tensor:
        """Greedy actions: uint8 (N, 4, 84, 84) -> int64 (N,), in eval mode without gradients.

        ``noise``: float (N, :attr:`noise_dim`), the standard-normal draws of a model that samples
        (the VAEs' z); ignored by deterministic models. Without it a sampling model draws from
        torch's global RNG. The previous train/eval mode is restored afterwards.
        """
        was_training = self.training
        self.eval()
        try:
            with torch.no_grad():
                obs = obs.to(self.device)
                logits = self(obs, noise) if self.noise_dim else self(obs)
                return logits.argmax(dim=1)
        finally:
            self.train(was_training)

    def predict_distribution(self, obs: Tensor, noise: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Greedy actions int64 (N,) and log-probabilities float32 (N, n_actions) of the same logits.

        Computed on a batch padded to a multiple of
        :data:`~bc_lightning.players.play_mode.BATCH_MULTIPLE` rows, so each row's numbers do not
        depend on how many envs played beside it. ``noise`` as for :meth:`predict_actions`.
        """
        was_training = self.training
        self.eval()
        try:
            with torch.no_grad():
                obs = obs.to(self.device)
                if self.noise_dim:
                    logits = padded_rows(self, obs, noise.to(self.device))
                else:
                    logits = padded_rows(self, obs)
                return logits.argmax(dim=1), torch.log_softmax(logits.float(), dim=1)
        finally:
            self.train(was_training)

    # ------------------------------------------------------------------------------ training
    def _losses(self, batch: Batch) -> tuple[Tensor, Tensor, dict[str, Tensor]]:  # pragma: no cover
        """One batch -> (total loss, logits (B, n_actions), named loss parts)."""
        raise NotImplementedError

    def _log_metrics(self, prefix: str, loss: Tensor, parts: dict[str, Tensor], logits: Tensor, y: Tensor) -> None:
        """Log ``{prefix}/loss``, ``{prefix}/loss_<part>`` and ``{prefix}/acc``.

        Train metrics are logged per step and val metrics per epoch; the names stay exactly as
        given (``on_step`` and ``on_epoch`` together would add ``_step``/``_epoch`` suffixes).
        """
        train = prefix == "train"
        opts = dict(on_step=train, on_epoch=not train, sync_dist=True, batch_size=y.shape[0])
        self.log(f"{prefix}/loss", loss.detach(), prog_bar=True, **opts)
        for name, value in parts.items():
            self.log(f"{prefix}/loss_{name}", value.detach(), **opts)
        acc = self.train_acc if train else self.val_acc
        acc(logits.detach(), y)
        self.log(f"{prefix}/acc", acc, prog_bar=not train, **opts)

    def training_step(self, batch: Batch, batch_idx: int) -> Tensor:
        loss, logits, parts = self._losses(batch)
        self._log_metrics("train", loss, parts, logits, batch[1])
        return loss

    def validation_step(self, batch: Batch, batch_idx: int) -> Tensor:
        loss, logits, parts = self._losses(batch)
        self._log_metrics("val", loss, parts, logits, batch[1])
        return loss

    def _total_steps(self) -> int:
        """All optimiser steps of the run (``trainer.estimated_stepping_batches``), as a finite int."""
        total = self.trainer.estimated_stepping_batches
        if not math.isfinite(total) or total < 1:
            raise ValueError(
                f"the cosine schedule needs a finite number of training steps, but the trainer "
                f"estimates {total}; set max_epochs (or max_steps) and use a sized dataloader"
            )
        return int(total)

    def configure_optimizers(self):
        """Adam with the cosine-to-zero schedule over all training steps, stepped every step."""
        opt = make_adam(self.parameters(), self.hparams["lr"])
        sched = torch.optim.lr_scheduler.LambdaLR(opt, CosineToZero(self._total_steps()))
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step", "frequency": 1}}


class VAEImitatorModule(ImitatorModule):
    """Shared parts of the two VAE imitators: encoder, decoder, predictor, reconstruction images.

    Subclasses call :meth:`_build_vae` after :meth:`_init_common`.
    """

    encoder: Encoder
    decoder: Decoder
    predictor: Predictor

    def _build_vae(self, latent_dim: int, predictor_hidden: int = 32) -> None:
        self.encoder = Encoder(latent_dim)
        self.decoder = Decoder(latent_dim)
        self.predictor = Predictor(latent_dim, self.hparams["n_actions"], predictor_hidden)
        self._grid_batch: tuple[Tensor, Tensor] | None = None

    def vae_pass(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Scaled input (N, 4, 84, 84) float -> (z_mean, z_logvar, z, recon logits (N, 4, 84, 84))."""
        mean, logvar = self.encoder(x)
        z = sample_z(mean, logvar)
        return mean, logvar, z, self.decoder(z)

    @property
    def noise_dim(self) -> int:
        """The latent size when predictions come from a sampled z, 0 with ``predict_from_mean``."""
        return 0 if self.hparams["predict_from_mean"] else int(self.hparams["latent_dim"])

    def forward(self, obs: Tensor, noise: Tensor | None = None) -> Tensor:
        """uint8 (N, 4, 84, 84) -> logits (N, n_actions), from the sampled z unless ``predict_from_mean``.

        ``noise`` float (N, latent_dim): the eps of the sample (see :func:`sample_z`).
        """
        mean, logvar = self.encoder(self.scale(obs))
        z = mean if self.hparams["predict_from_mean"] else sample_z(mean, logvar, noise)
        return self.predictor(z)

    def _keep_for_grid(self, batch_idx: int, x: Tensor, recon_logits: Tensor) -> None:
        """Keep the first validation batch's first samples for :meth:`on_validation_epoch_end`."""
        if batch_idx == 0:
            n = N_GRID_SAMPLES
            self._grid_batch = (x[:n].detach().cpu(), torch.sigmoid(recon_logits[:n].detach()).cpu())

    def on_validation_epoch_end(self) -> None:
        """Log ``val/reconstructions`` to every TensorBoard logger (not during the sanity check)."""
        kept, self._grid_batch = self._grid_batch, None
        if kept is None or self.trainer.sanity_checking:
            return
        grid = make_recon_grid(*kept)
        for logger in self.loggers:
            if isinstance(logger, TensorBoardLogger):
                logger.experiment.add_image("val/reconstructions", grid, self.global_step)
