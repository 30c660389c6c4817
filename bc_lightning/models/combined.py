"""The Combined VAE/Predictor (paper Section III, Fig. 2; SPEC section 4)."""

from __future__ import annotations

from torch import Tensor

from bc_lightning.models.imitator_module import Batch, VAEImitatorModule, prediction_target
from bc_lightning.models.blocks import kernel_l2
from bc_lightning.models.losses import kl_divergence, prediction_loss, recon_bce


class CombinedVAE(VAEImitatorModule):
    """VAE and predictor trained jointly on one loss.

    ``loss = recon + kl + alpha * CE + l2 * sum of squared kernels`` (encoder, decoder and
    predictor), with the predictor on the sampled z. Logs ``{train,val}/loss``, ``loss_recon``,
    ``loss_kl``, ``loss_pred`` (unweighted CE), ``loss_l2`` (weighted) and ``acc``.

    Args:
        n_actions: size of the game's minimal action set.
        game: game name, for example ``"Breakout"``.
        latent_dim: size of z.
        lr: initial Adam learning rate (cosine decay to 0 over all steps).
        l2: lambda, the weight of the kernel L2 term.
        alpha: weight of the prediction cross-entropy.
        predictor_hidden: width of the predictor's hidden layer.
        predict_from_mean: predict actions from z_mean instead of a sampled z at inference.
    """

    MODEL_NAME = "combined"

    def __init__(
        self,
        n_actions: int,
        game: str,
        latent_dim: int = 32,
        lr: float = 1e-3,
        l2: float = 1e-2,
        alpha: float = 1000.0,
        predictor_hidden: int = 32,
        predict_from_mean: bool = False,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        self._init_common()
        self._build_vae(latent_dim, predictor_hidden)

    def _compute(self, batch: Batch) -> tuple[Tensor, Tensor, dict[str, Tensor], Tensor, Tensor]:
        """One batch -> (loss, logits, loss parts, scaled input x, recon logits)."""
        x = self.scale(batch[0])
        mean, logvar, z, recon_logits = self.vae_pass(x)
        logits = self.predictor(z)
        rec = recon_bce(recon_logits, x)
        kl = kl_divergence(mean, logvar)
        ce = prediction_loss(logits, prediction_target(batch))
        l2 = self.hparams["l2"] * kernel_l2(self.encoder, self.decoder, self.predictor)
        loss = rec + kl + self.hparams["alpha"] * ce + l2
        return loss, logits, {"recon": rec, "kl": kl, "pred": ce, "l2": l2}, x, recon_logits

    def _losses(self, batch: Batch) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
        loss, logits, parts, _, _ = self._compute(batch)
        return loss, logits, parts

    def validation_step(self, batch: Batch, batch_idx: int) -> Tensor:
        loss, logits, parts, x, recon_logits = self._compute(batch)
        self._log_metrics("val", loss, parts, logits, batch[1])
        self._keep_for_grid(batch_idx, x, recon_logits)
        return loss
