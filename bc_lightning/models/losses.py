"""Loss terms of the imitators (SPEC section 4), as pure functions.

Reductions follow the authors' Keras code, which the SPEC states exactly: the reconstruction is
averaged over the 4 channels but SUMMED over the 84x84 pixels, while the KL is averaged over the
latent dimensions. The resulting scale (a few thousand for the reconstruction) is why the
prediction term carries alpha = 1000.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

#: Weight of the prediction term in the Combined VAE's loss (paper: alpha = 1000).
ALPHA = 1000.0


def recon_bce_per_sample(logits: Tensor, target: Tensor) -> Tensor:
    """Per-sample reconstruction BCE: mean over channels, sum over pixels.

    Args:
        logits: (N, C, H, W) float, the decoder's pre-sigmoid output.
        target: (N, C, H, W) float in [0, 1], the scaled input.

    Returns:
        (N,) float.
    """
    # Under bf16 autocast the decoder emits bf16 logits; a sum over 28,224 pixels needs fp32.
    per_pixel = F.binary_cross_entropy_with_logits(logits.float(), target.float(), reduction="none")
    return per_pixel.mean(dim=1).sum(dim=(1, 2))


def recon_bce(logits: Tensor, target: Tensor) -> Tensor:
    """Reconstruction loss: :func:`recon_bce_per_sample` averaged over the batch. Scalar float."""
    return recon_bce_per_sample(logits, target).mean()


def kl_divergence(mean: Tensor, logvar: Tensor) -> Tensor:
    """KL term: -0.5 * mean over batch AND latent dims of (1 + logvar - mean^2 - exp(logvar)).

    This is the usual per-sample KL to N(0, I) divided by the latent size.

    Args:
        mean: (N, D) float, z_mean.
        logvar: (N, D) float, z_logvar.

    Returns:
        Scalar float.
    """
    mean, logvar = mean.float(), logvar.float()  # fp32 even under bf16 autocast
    return -0.5 * torch.mean(1.0 + logvar - mean.pow(2) - logvar.exp())


def prediction_loss(logits: Tensor, actions: Tensor) -> Tensor:
    """Categorical cross-entropy, mean over the batch.

    Args:
        logits: (N, A) float, pre-softmax action scores.
        actions: (N,) int64 action labels in [0, A), or (N, A) float probabilities (soft targets:
            the cross-entropy to that distribution, which one-hot rows make the labels' own).

    Returns:
        Scalar float.
    """
    return F.cross_entropy(logits.float(), actions.float() if actions.is_floating_point() else actions)


def combined_loss(
    recon: Tensor, kl: Tensor, pred: Tensor, kernel_sq: Tensor, *, alpha: float = ALPHA, lam: float = 1e-2
) -> Tensor:
    """Combined VAE/Predictor objective: recon + kl + alpha * pred + lam * kernel_sq (all scalars).

    ``kernel_sq`` is the unweighted sum of squared kernels (:func:`~bc_lightning.models.blocks.kernel_l2`).
    """
    return recon + kl + alpha * pred + lam * kernel_sq
