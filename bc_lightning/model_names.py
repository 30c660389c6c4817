"""The imitators' names (``model=combined|cnn|separate``) and the classes they name, without importing torch.

The one place that reads a model's name from its config's ``_target_``; the registry of the
classes themselves is :data:`bc_lightning.models.MODELS` (a test keeps the two in step).
"""

from __future__ import annotations

#: model name -> class name of its LightningModule.
MODEL_CLASS_NAMES = {"combined": "CombinedVAE", "cnn": "CNNImitator", "separate": "SeparateVAE"}


def model_name_of(cfg) -> str | None:
    """``combined``, ``cnn`` or ``separate`` from ``cfg.model._target_``; ``None`` for anything else."""
    target = str((cfg.get("model") or {}).get("_target_", ""))
    cls = target.rsplit(".", 1)[-1]
    return next((name for name, c in MODEL_CLASS_NAMES.items() if c == cls), None)
