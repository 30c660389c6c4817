"""The CNN imitator: the player's own architecture trained from scratch (SPEC section 4)."""

from __future__ import annotations

from torch import Tensor

from bc_lightning.models.imitator_module import Batch, ImitatorModule, prediction_target
from bc_lightning.models.blocks import NatureCNN, kernel_l2
from bc_lightning.models.losses import prediction_loss


class CNNImitator(ImitatorModule):
    """Discriminative baseline: NatureCNN on the scaled stack, ``loss = CE + l2 * sum of squared kernels``.

    Logs ``{train,val}/loss``, ``loss_pred`` (CE), ``loss_l2`` (weighted) and ``acc``.

    Args:
        n_actions: size of the game's minimal action set.
        game: game name, for example ``"Breakout"``.
        lr: initial Adam learning rate (cosine decay to 0 over all steps).
        l2: lambda, the weight of the kernel L2 term.
    """

    MODEL_NAME = "cnn"

    def __init__(self, n_actions: int, game: str, lr: float = 1e-3, l2: float = 1e-4) -> None:
        super().__init__()
        self.save_hyperparameters()
        self._init_common()
        self.net = NatureCNN(n_actions)

    def forward(self, obs: Tensor) -> Tensor:
        """uint8 (N, 4, 84, 84) -> logits float (N, n_actions)."""
        return self.net(self.scale(obs))

    def _losses(self, batch: Batch) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
        logits = self(batch[0])
        ce = prediction_loss(logits, prediction_target(batch))
        l2 = self.hparams["l2"] * kernel_l2(self.net)
        return ce + l2, logits, {"pred": ce, "l2": l2}
