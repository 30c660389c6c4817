"""The three imitators and how to load them.

* :class:`~bc_lightning.models.combined.CombinedVAE` (``"combined"``)
* :class:`~bc_lightning.models.cnn.CNNImitator` (``"cnn"``)
* :class:`~bc_lightning.models.separate.SeparateVAE` (``"separate"``)

:func:`load_imitator` rebuilds any of them from a Lightning checkpoint without Hydra.
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch

from bc_lightning.checkpoint_io import load_checkpoint
from bc_lightning.models.imitator_module import ImitatorModule
from bc_lightning.models.cnn import CNNImitator
from bc_lightning.models.combined import CombinedVAE
from bc_lightning.models.separate import SeparateVAE, StageCheckpoint
from bc_lightning.models.shipped import is_shipped_weights, read_shipped_weights, shipped_card

log = logging.getLogger(__name__)

MODELS: dict[str, type[ImitatorModule]] = {
    "combined": CombinedVAE,
    "cnn": CNNImitator,
    "separate": SeparateVAE,
}


def get_model_class(name: str) -> type[ImitatorModule]:
    """The imitator class for ``name``; raises ValueError listing the three choices otherwise."""
    try:
        return MODELS[name]
    except (KeyError, TypeError):
        raise ValueError(f"Unknown imitator {name!r}. Choose one of: {', '.join(MODELS)}.") from None


def load_imitator(
    path: str | Path,
    game: str | None = None,
    n_actions: int | None = None,
    map_location: str | torch.device = "cpu",
) -> ImitatorModule:
    """Load an imitator of any of the three kinds, in eval mode, from a Lightning checkpoint or a
    shipped ``.npz`` (:mod:`~bc_lightning.models.shipped`: float16 weights, no pickle).

    The class comes from the checkpoint's ``model_name`` hparam. When ``game`` or ``n_actions``
    are given they must match the checkpoint's, else ValueError names both sides.
    """
    path = Path(path)
    if is_shipped_weights(path):
        hp, state = read_shipped_weights(path)
    else:
        state = None
        hp = load_checkpoint(path).get("hyper_parameters")  # weights only; one that carries code is refused
    if not hp or "model_name" not in hp:
        raise ValueError(f"checkpoint {path} has no imitator hyper_parameters (model_name missing)")
    cls = get_model_class(hp["model_name"])
    asked = []
    if game is not None and hp.get("game") != game:
        asked.append(f"game {game}")
    if n_actions is not None and hp.get("n_actions") != n_actions:
        asked.append(f"{n_actions} actions")
    if asked:
        raise ValueError(
            f"checkpoint {path} is a {hp['model_name']} imitator for {hp.get('game')} with "
            f"{hp.get('n_actions')} actions, but {' and '.join(asked)} was asked for"
        )
    if state is None:
        model = cls.load_from_checkpoint(path, map_location=map_location, weights_only=True)
    else:  # float16 storage; load_state_dict copies into the float32 parameters
        model = cls(**{k: v for k, v in hp.items() if k != "model_name"})
        model.load_state_dict(state)
        model.to(map_location)
    model.eval()
    log.info("Loaded %s imitator for %s from %s", hp["model_name"], hp.get("game"), path)
    return model


def checkpoint_provenance(path: str | Path) -> dict:
    """Which weights a Lightning checkpoint holds, from the ModelCheckpoint states saved in it.

    Returns ``{"weights": "best" | "final" | "unknown", "epoch": int | None, "global_step": int | None}``:
    ``best`` when the file is the one a monitored ModelCheckpoint (``val/acc``) kept as its best,
    ``final`` when it is the end-of-epoch save of the unmonitored one (``last.ckpt``, the latest
    epoch), ``unknown`` when the file records neither (a checkpoint saved by hand, or renamed).
    """
    path = Path(path)
    if is_shipped_weights(path):
        card = shipped_card(path)
        return {"weights": card.get("weights", "unknown"), "epoch": card.get("epoch"),
                "global_step": card.get("global_step")}
    ckpt = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    weights = "unknown"
    for key, state in (ckpt.get("callbacks") or {}).items():
        if not str(key).startswith("ModelCheckpoint") or not isinstance(state, dict):
            continue
        # Lightning sets best_model_path to the file it is about to write before writing it.
        if Path(str(state.get("best_model_path") or "")).name == path.name:
            weights = "best" if state.get("monitor") else "final"
            break
    return {"weights": weights, "epoch": ckpt.get("epoch"), "global_step": ckpt.get("global_step")}


__all__ = [
    "MODELS",
    "CNNImitator",
    "CombinedVAE",
    "ImitatorModule",
    "SeparateVAE",
    "StageCheckpoint",
    "checkpoint_provenance",
    "get_model_class",
    "load_imitator",
]
