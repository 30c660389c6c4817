"""``python -m bc_lightning.train game=Breakout model=combined``: data, training, results.json.

The flow: compose the config, get or generate the dataset, fit with the Lightning Trainer,
write ``results.json`` in the run folder. ``train(cfg)`` returns the metrics, and the Hydra
entry point returns ``cfg.optimized_metric`` so that sweepers can optimize it.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from bc_lightning import conf_dir
from bc_lightning.paper import protocol_deviations

log = logging.getLogger(__name__)


def trajectories_needed(protocol, split_cfg, train_trajectories: int | None) -> int:
    """Trajectories the dataset must hold: the protocol's, plus extra ones when the requested
    training-set size exceeds the training pool of the base split (Fig. 3)."""
    from bc_lightning.data.datamodule import split_trajectories

    base = protocol.trajectories
    if train_trajectories is None:
        return base
    pseudo = [{"index": s.index, "random_actions": s.random_actions} for s in protocol.specs(base)]
    pool, _ = split_trajectories(pseudo, base=base, val_fraction=split_cfg.val_fraction, seed=split_cfg.seed)
    return base + max(0, int(train_trajectories) - len(pool))


def build_datamodule(cfg: DictConfig, player):
    """Get or generate the configured dataset and wrap it in the DataModule; returns (dm, info)."""
    from bc_lightning.data.datamodule import AtariDataModule
    from bc_lightning.data.generate import ensure_dataset
    from bc_lightning.data.protocol import Protocol

    d = cfg.data
    protocol = Protocol.from_config(d.protocol)
    need = trajectories_needed(protocol, d.split, d.train_trajectories)
    reader, info = ensure_dataset(cfg.game.name, player, protocol, d.cache_root, n_envs=d.n_envs,
                                  workers=d.workers,
                                  trajectories=need, verify=d.verify)
    dm = AtariDataModule(
        reader,
        base_trajectories=protocol.trajectories,
        val_fraction=d.split.val_fraction,
        split_seed=d.split.seed,
        train_trajectories=d.train_trajectories,
        batch_size=d.batch_size,
        num_workers=d.num_workers,
        pin_memory=d.pin_memory,
        shuffle_seed=d.shuffle_seed,
    )
    return dm, info


def _resolve_ckpt(ckpt_path: str | None, out_dir: Path) -> str | None:
    if ckpt_path != "last":
        return ckpt_path
    last = out_dir / "checkpoints" / "last.ckpt"
    if last.is_file():
        log.info("resuming from %s", last)
        return str(last)
    log.warning("ckpt_path=last but %s does not exist: starting from scratch", last)
    return None


def fit(cfg: DictConfig, dm, out_dir: Path):
    """Build ``cfg.model``, its callbacks, logger and Trainer, and fit on ``dm``; returns (trainer, model, callbacks)."""
    from hydra.utils import instantiate

    model = instantiate(cfg.model)
    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values() if c is not None and "_target_" in c]
    logger = instantiate(cfg.logger) if cfg.get("logger") else False
    # A multi-stage model (the Separate VAE) knows how many epochs it needs in all.
    max_epochs = int(getattr(model, "total_epochs", None) or cfg.trainer.max_epochs)
    trainer = instantiate(cfg.trainer, callbacks=callbacks, logger=logger, max_epochs=max_epochs)
    trainer.fit(model, datamodule=dm, ckpt_path=_resolve_ckpt(cfg.get("ckpt_path"), out_dir))
    return trainer, model, callbacks


def train(cfg: DictConfig) -> dict:
    """Run the whole pipeline for one (game, model) and return the metrics dict."""
    import lightning as L
    from hydra.utils import instantiate

    from bc_lightning.games import check_game

    t0 = time.time()
    game = check_game(cfg.game.name)
    out_dir = Path(cfg.paths.output_dir)
    L.seed_everything(cfg.seed, workers=True)
    if cfg.get("torch_threads"):
        import torch

        # Two 1-thread runs side by side beat one 2-thread run on a 2-core machine.
        torch.set_num_threads(int(cfg.torch_threads))

    from bc_lightning.players import PlayerLoadError

    try:
        player = instantiate(cfg.player)
    except Exception as e:  # Hydra wraps the loader's error
        cause = e if isinstance(e, PlayerLoadError) else e.__cause__
        if not (cfg.get("skip_missing_player") and isinstance(cause, PlayerLoadError)):
            raise
        # Table III over all games: a game without a player is listed, never silently substituted.
        log.warning("skipping %s: %s", game, cause)
        from bc_lightning.models import MODELS

        model_name = next((k for k, v in MODELS.items() if cfg.model._target_.endswith("." + v.__name__)), "?")
        results = {"game": game, "model": model_name, "status": "skipped: no player",
                   "reason": str(cause)}
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "results.json").write_text(json.dumps(results, indent=2))
        return results
    dm, data_info = build_datamodule(cfg, player)
    trainer, model, callbacks = fit(cfg, dm, out_dir)

    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1}
    ckpts = [c for c in callbacks if isinstance(c, L.pytorch.callbacks.ModelCheckpoint)]
    ckpt_cb = next((c for c in ckpts if c.monitor), None)      # best by val/acc
    last_cb = next((c for c in ckpts if not c.monitor), None)  # end of the latest epoch
    best = float(ckpt_cb.best_model_score) if ckpt_cb is not None and ckpt_cb.best_model_score is not None else None
    results = {
        "game": game,
        "model": str(model.hparams.get("model_name", type(model).__name__)),
        "player": {"name": player.name, "identity": player.identity},
        "dataset": {"dir": data_info["dataset_dir"], **dm.counts()},
        "val_acc_final": metrics.get("val/acc"),
        "val_acc_best": best,
        "val_loss_recon_final": metrics.get("val/loss_recon"),
        "epochs_trained": int(trainer.current_epoch),
        "global_steps": int(trainer.global_step),
        "wall_time_s": round(time.time() - t0, 1),
        "generation": {k: data_info[k] for k in ("generated", "generated_steps", "wall_time_s")},
        "checkpoints": {
            "best": ckpt_cb.best_model_path if ckpt_cb else None,
            "last": (last_cb.best_model_path if last_cb else None) or (ckpt_cb.last_model_path if ckpt_cb else None),
        },
        "seed": int(cfg.seed),
        "label": _label(cfg),
        "metrics": metrics,
    }
    # Algorithm-1 evaluation callbacks leave their results on the trainer.
    for c in callbacks:
        results.update(getattr(c, "results", None) or {})
    if trainer.is_global_zero:
        if trainer.logger is not None and hasattr(trainer.logger, "log_hyperparams"):
            hp = {k: v for k, v in _flat(OmegaConf.to_container(cfg, resolve=True)).items()
                  if isinstance(v, (int, float, str, bool))}
            trainer.logger.log_hyperparams(hp, {"hp/val_acc_best": best or 0.0, "hp/val_acc_final": results["val_acc_final"] or 0.0})
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "results.json").write_text(json.dumps(results, indent=2))
        log.info("wrote %s", out_dir / "results.json")
    return results


def _label(cfg: DictConfig) -> str | None:
    """How this run departs from the paper's protocol (``None``: it does not)."""
    callbacks = cfg.get("callbacks") or {}
    evaluates = any(c is not None and "Algorithm1" in str(c.get("_target_", "")) for c in callbacks.values())
    return "; ".join(protocol_deviations(cfg, evaluation=evaluates)) or None


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "/"))
        else:
            out[key] = v
    return out


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="train")
def main(cfg: DictConfig) -> float | None:
    results = train(cfg)
    print(json.dumps({k: results.get(k) for k in ("game", "model", "status", "val_acc_final", "val_acc_best",
                                                  "epochs_trained", "wall_time_s")}, indent=2))
    value = results.get("metrics", {}).get(cfg.get("optimized_metric") or "", None)
    return value


if __name__ == "__main__":
    main()
