"""The training's TensorBoard logger: a named run, and metrics before bookkeeping in the Scalars tab.

TensorBoard shows a run by its folder under ``--logdir``. Lightning's default (``version=""``)
writes into ``tensorboard/`` itself, so ``tensorboard --logdir <run>/tensorboard`` listed the
run as ``.``. Here every run writes into ``tensorboard/<run_name>`` (e.g. ``Breakout_combined``).

The Scalars tab sorts cards by tag, and Lightning adds an ``epoch`` scalar to every logging
call; ``LearningRateMonitor`` logs ``lr-Adam``. Both are bookkeeping, and they sorted before the
metrics (``epoch`` < ``eval/`` < ``train/``). They are kept, under ``trainer/``, which sorts
after ``eval/``, ``hp/`` and ``train/``: the first card is a metric.
"""

from __future__ import annotations

from typing import Any

from lightning.pytorch.loggers import TensorBoardLogger
from lightning.pytorch.utilities import rank_zero_only

#: Where the bookkeeping scalars go (after the metrics' groups in TensorBoard's sort order).
BOOKKEEPING_GROUP = "trainer"


def scalar_tag(key: str) -> str:
    """The TensorBoard tag of a logged key: ``epoch`` and ``lr-*`` move under ``trainer/``."""
    if key == "epoch" or key.startswith("lr-"):
        return f"{BOOKKEEPING_GROUP}/{key}"
    return key


class RunTensorBoardLogger(TensorBoardLogger):
    """A TensorBoardLogger writing to ``<save_dir>/tensorboard/<run_name>``, bookkeeping under ``trainer/``.

    ``run_name`` is required: the training sets it from the game, the model and the run tag
    (:func:`bc_lightning.training.tensorboard_run_name`) when the config leaves it null.
    """

    def __init__(self, save_dir: str, run_name: str | None = None, **kwargs: Any) -> None:
        if not run_name or "/" in run_name:
            raise ValueError(f"logger.run_name={run_name!r}: give a non-empty name without '/' (e.g. Breakout_combined)")
        kwargs.setdefault("default_hp_metric", False)
        super().__init__(save_dir, name="tensorboard", version=run_name, **kwargs)

    @rank_zero_only
    def log_metrics(self, metrics: dict[str, float], step: int | None = None) -> None:
        super().log_metrics({scalar_tag(k): v for k, v in metrics.items()}, step)
