"""Trained imitators that ship with the package, so ``evaluate`` and ``synthesize`` run at once.

A shipped imitator is two files in ``bc_lightning/models/embedded/``:

* ``<Game>-<model>.npz``: the weights, float16, one array per ``state_dict`` key, and the
  constructor's hyperparameters as a JSON string (``__hparams__``). ``np.load(allow_pickle=False)``
  reads it: no pickle at all, unlike a Lightning checkpoint.
* ``<Game>-<model>.json``: its card. Which committed result it comes from, the checkpoint's
  epoch and step, validation accuracy of the float32 and the float16 weights under fixed noise,
  and the empirical latent prior (mean and covariance of the training set's latent means) so that
  ``synthesize prior=empirical`` needs no dataset.

``ckpt=embedded`` (synthesize) and ``checkpoints=[embedded]`` (evaluate) name the shipped
imitator of the configured game; :func:`resolve_imitator_path` turns the word into the file.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

EMBEDDED_IMITATORS_DIR = Path(__file__).resolve().parent / "embedded"
EMBEDDED_WORD = "embedded"
_HPARAMS_KEY = "__hparams__"


def shipped_imitators() -> dict[str, Path]:
    """``{"<Game>-<model>": path of its .npz}`` for every shipped imitator, sorted."""
    return {p.stem: p for p in sorted(EMBEDDED_IMITATORS_DIR.glob("*.npz"))}


def resolve_imitator_path(spec: str, game: str) -> str:
    """``spec`` unchanged, or for ``"embedded"`` / ``"embedded:<model>"`` the shipped file of ``game``.

    Raises ValueError naming the shipped imitators when ``game`` has none of that model.
    """
    word, _, model = str(spec).partition(":")
    if word != EMBEDDED_WORD:
        return str(spec)
    ours = {stem: p for stem, p in shipped_imitators().items() if stem.split("-")[0] == game}
    if model:
        ours = {s: p for s, p in ours.items() if s == f"{game}-{model}"}
    if not ours:
        have = ", ".join(f"game={s.split('-')[0]} ({s.split('-')[1]})" for s in shipped_imitators()) or "none"
        raise ValueError(f"{spec!r}: no imitator for {game}{' of model ' + model if model else ''} ships "
                         f"with the package; shipped: {have}. Set the game, or give a checkpoint path.")
    return str(next(iter(ours.values())))


def is_shipped_weights(path: str | Path) -> bool:
    """Whether ``path`` names a shipped-weights file (``.npz``) rather than a Lightning checkpoint."""
    return Path(path).suffix == ".npz"


def read_shipped_weights(path: str | Path) -> tuple[dict, dict]:
    """``(hyper_parameters, state_dict)`` of a shipped ``.npz``; torch tensors as stored (float16).

    Raises ValueError naming the file when it is not one.
    """
    import torch

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            hp = json.loads(z[_HPARAMS_KEY].item())
            state = {k: torch.from_numpy(z[k].copy()) for k in z.files if k != _HPARAMS_KEY}
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise ValueError(f"{path} is not a shipped imitator's weights file ({type(e).__name__}: {e}); "
                         "give a .ckpt written by training, or an .npz written by python -m bc_lightning.models.ship") from None
    return hp, state


def write_shipped_weights(ckpt: dict, out: Path) -> None:  # ckpt: a Lightning checkpoint's dict
    """Write a Lightning checkpoint's ``state_dict`` in float16 and its hparams to ``out`` (.npz).

    Float tensors are halved; integer buffers (none in the three imitators today) keep their dtype.
    The same checkpoint gives the same bytes. Written to a temporary name and renamed, so a killed export leaves no file that looks complete.
    """
    arrays = {}
    for k, v in ckpt["state_dict"].items():
        v = v.detach().cpu()
        arrays[k] = (v.half() if v.is_floating_point() else v).numpy()
    arrays[_HPARAMS_KEY] = np.array(json.dumps(dict(ckpt["hyper_parameters"]), sort_keys=True))
    tmp = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as zf:
        for k in sorted(arrays):
            # A fixed timestamp: the same checkpoint gives the same bytes (np.savez stamps the time).
            with zf.open(zipfile.ZipInfo(f"{k}.npy", date_time=(1980, 1, 1, 0, 0, 0)), "w") as f:
                np.lib.format.write_array(f, np.require(arrays[k], requirements="C"), allow_pickle=False)
    tmp.replace(out)


def shipped_card(path: str | Path) -> dict:
    """The JSON card next to a shipped ``.npz`` (``{}`` when it has none)."""
    card = Path(path).with_suffix(".json")
    return json.loads(card.read_text()) if card.is_file() else {}
