"""What an imitator's prediction term learns from a dataset: the one definition that the config
schema (``data.targets``), the datamodule and the runs' labels share."""

from __future__ import annotations

import enum


class Targets(enum.Enum):
    """``selected``: the player's selected action, int64 (B,) (the paper's). ``distribution``: the
    distribution the player drew it from, as the dataset records it, float32 (B, A) (soft targets:
    a distillation; one-hot, so the same loss, for a greedy player)."""

    selected = "selected"
    distribution = "distribution"

    @classmethod
    def of(cls, value: "Targets | str | None") -> "Targets":
        """``value`` as a member; ``None`` (a config from before the setting) is ``selected``."""
        if value is None or isinstance(value, cls):
            return value or cls.selected
        try:
            return cls(str(value))
        except ValueError:
            raise ValueError(f"targets must be one of {[t.value for t in cls]}, got {value!r}") from None
