"""Ship a trained imitator of a committed result inside the package (see :mod:`~bc_lightning.models.shipped`).

    python -m bc_lightning.models.ship outputs/table3_cpu/MsPacman/combined \\
        --result results/table3_mspacman/combined/results.json

Reads the run's checkpoint (``--which best`` by default, the one the committed row evaluated),
writes its weights in float16 without pickle, and measures on the run's own validation split,
under fixed noise, the accuracy of the float32 checkpoint and of the shipped float16 weights. The
card also keeps a fixed sample for the tests (the first validation trajectory: its content hashes
and both weights' correct counts) and the empirical latent prior of the training set.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from bc_lightning.checkpoint_io import load_checkpoint
from bc_lightning.data.store import atomic_write_json
from bc_lightning.models import load_imitator
from bc_lightning.models.latent import latent_means, latent_prior
from bc_lightning.models.shipped import EMBEDDED_IMITATORS_DIR, write_shipped_weights
from bc_lightning.recorded_paths import portable_path, resolve_recorded_path
from bc_lightning.utils import sha256_file

log = logging.getLogger(__name__)

#: The noise of a sampling imitator's validation predictions: one generator, samples in split order.
NOISE_SEED = 0


def fixed_noise_correct(model, loader, noise_seed: int = NOISE_SEED) -> tuple[int, int]:
    """(correct, samples) of ``model``'s greedy actions over ``loader``'s ``(obs, y[, distribution])`` batches.

    A VAE's z is sampled with noise drawn, batch after batch, from one generator seeded
    ``noise_seed``: the same loader gives the same count on every machine and every call.
    """
    g = torch.Generator().manual_seed(noise_seed)
    correct = total = 0
    for obs, y, *_ in loader:  # a third element, the recorded distribution, is not needed here
        noise = torch.randn(len(y), model.noise_dim, generator=g) if model.noise_dim else None
        correct += int((model.predict_actions(obs, noise) == y).sum())
        total += len(y)
    return correct, total


def _run_datamodule(run: Path):
    """The run's own DataModule (its data and player, from ``<run>/.hydra/config.yaml``)."""
    from hydra.utils import instantiate

    from bc_lightning.data.datamodule_factory import build_datamodule

    cfg = OmegaConf.load(run / ".hydra" / "config.yaml")
    cfg.paths.output_dir = str(run)  # the run's ${hydra:...} value, which resolves only inside Hydra
    return build_datamodule(cfg, instantiate(cfg.player))[0], cfg


def trajectory_batches(reader, index: int, batch: int = 256) -> list:
    """One trajectory's ``(obs uint8 (B, 4, 84, 84), selected int64 (B,))`` batches, in step order.

    The card's sample counts are measured on these batches; the noise stream depends on them.
    """
    from bc_lightning.data.datamodule import StackDataset

    ds = StackDataset(reader, [index])
    return [ds[np.arange(s, min(s + batch, len(ds)))] for s in range(0, len(ds), batch)]


def ship(run: Path, result: Path, which: str = "best", out_dir: Path = EMBEDDED_IMITATORS_DIR) -> dict:
    """Write ``<Game>-<model>.npz`` and its card from the run of the committed ``result``; returns the card."""
    committed = json.loads(result.read_text())
    ckpt_path = Path(resolve_recorded_path(json.loads((run / "results.json").read_text())["checkpoints"][which], run))
    ckpt = load_checkpoint(ckpt_path)
    hp = ckpt["hyper_parameters"]
    stem = f"{hp['game']}-{hp['model_name']}"
    out_dir.mkdir(parents=True, exist_ok=True)
    npz = out_dir / f"{stem}.npz"
    write_shipped_weights(ckpt, npz)
    full, shipped = load_imitator(ckpt_path), load_imitator(npz)
    dm, cfg = _run_datamodule(run)
    val = {name: fixed_noise_correct(m, dm.val_dataloader()) for name, m in (("float32", full), ("float16", shipped))}
    first = dm.val_idx[0]
    rec = dm.reader.records[first]
    sample = {name: fixed_noise_correct(m, trajectory_batches(dm.reader, first))[0] for name, m in
              (("float32", full), ("float16", shipped))}
    prior = latent_prior(latent_means(shipped, dm.train_dataloader(), None)) if hasattr(shipped, "decoder") else None
    card = {
        "name": stem,
        "game": hp["game"],
        "model": hp["model_name"],
        "result": portable_path(result, Path.cwd()),
        "label": committed.get("label"),
        "player": committed["player"],
        "weights": which,
        "epoch": ckpt.get("epoch"),
        "global_step": ckpt.get("global_step"),
        "checkpoint_sha256": sha256_file(ckpt_path),
        "stored_dtype": "float16",
        "protocol": OmegaConf.to_container(cfg.data.protocol),
        "split": OmegaConf.to_container(cfg.data.split),
        "val_trajectories": list(map(int, dm.val_idx)),
        "committed_val_acc_best": committed.get("val_acc_best"),
        "noise_seed": NOISE_SEED,
        "val_fixed_noise": {k: {"correct": c, "samples": n, "acc": c / n} for k, (c, n) in val.items()},
        "sample": {"trajectory": int(first), "length": int(rec["length"]), "frames_sha256": rec["frames_sha256"],
                   "labels_sha256": rec["labels_sha256"], "correct": sample},
    }
    if prior is not None:
        mean, cov, n = prior
        card["latent_prior"] = {"samples": n, "mean": mean.tolist(), "cov": cov.tolist()}
    atomic_write_json(npz.with_suffix(".json"), card)  # whole or not at all, as the weights
    return card


def main() -> None:
    p = argparse.ArgumentParser(prog="python -m bc_lightning.models.ship", description=__doc__.split("\n")[0])
    p.add_argument("run", type=Path, help="the training run folder (holds results.json and checkpoints/)")
    p.add_argument("--result", type=Path, required=True, help="the committed results.json of that run")
    p.add_argument("--which", default="best", choices=["best", "last"])
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    card = ship(args.run, args.result, args.which)
    v = card["val_fixed_noise"]
    print(f"{card['name']}: val acc float32 {v['float32']['acc']:.4f}, float16 {v['float16']['acc']:.4f} "
          f"(committed best {card['committed_val_acc_best']:.4f}); sample trajectory {card['sample']['trajectory']}: "
          f"{card['sample']['correct']} of {card['sample']['length']}")


if __name__ == "__main__":
    main()
