"""``python -m bc_lightning.synthesize ckpt=<combined checkpoint>``: synthetic frames (Fig. 4).

Fits the mean and covariance of the latent means over the training set, samples latents from
N(mu, Sigma) (or N(0, I)), decodes them to frame stacks, runs the predictor, and saves for each
action group the top-k stacks by the group's total probability, plus a traversal of every
latent dimension. Grids go to PNG files and to TensorBoard.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig

from bc_lightning import conf_dir
from bc_lightning.cli_errors import cli_errors, run_cli
from bc_lightning.config_checks import check_synthesize
from bc_lightning.console import quiet_console
# The latent-space helpers live in the library; re-exported for ``from bc_lightning.synthesize import ...``.
from bc_lightning.models.latent import (  # noqa: F401
    DIRECTIONS,
    action_groups,
    decode,
    latent_means,
    latent_prior,
    stack_grid,
    synthetic_frames_figure,
    traversal_figure,
)

log = logging.getLogger(__name__)

def with_training_data(cfg: DictConfig) -> DictConfig:
    """``cfg`` with the data and player of the run the checkpoint came from.

    A checkpoint in ``<run>/checkpoints/`` was trained on the data in ``<run>/.hydra/config.yaml``;
    the empirical prior must be fitted on that data, not on the paper's default. Data or player
    overrides on this command line win. Says before anything is generated.
    """
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf


    run_cfg = Path(cfg.ckpt).expanduser().resolve().parent.parent / ".hydra" / "config.yaml"
    try:
        given = {o.split("=", 1)[0].lstrip("+~").split(".")[0] for o in HydraConfig.get().overrides.task}
    except ValueError:  # called without Hydra's app
        given = set()
    cfg = cfg.copy()
    if run_cfg.is_file():
        run = OmegaConf.load(run_cfg)
        OmegaConf.set_struct(cfg, False)
        for key in ("data", "player", "rules"):  # rules: the data's protocol interpolates them
            if key not in given and key in run:
                cfg[key] = run[key]
        if "paths" not in given and "cache_dir" in run.get("paths", {}):
            cfg.paths.cache_dir = run.paths.cache_dir  # where that run found its dataset
        log.info("data and player of the training run: %s", run_cfg)
    else:
        log.warning("%s is not inside a run folder (no %s): using the configured data (data.protocol.trajectories=%s)",
                    cfg.ckpt, run_cfg, cfg.data.protocol.trajectories)
    return cfg


def empirical_prior(cfg: DictConfig, model) -> tuple[np.ndarray, np.ndarray, int]:
    """(mean (d,), covariance (d, d), samples encoded) of the latent means of the training data.

    A shipped imitator's card holds them, fitted on all of its training set: no data is needed.
    Otherwise they are fitted here on the data of the checkpoint's run (:func:`with_training_data`).
    """
    from hydra.utils import instantiate

    from bc_lightning.data.datamodule_factory import build_datamodule
    from bc_lightning.models.shipped import is_shipped_weights, shipped_card

    prior = shipped_card(cfg.ckpt).get("latent_prior") if is_shipped_weights(cfg.ckpt) else None
    if prior:
        log.info("empirical prior from the shipped card (%d training samples encoded)", prior["samples"])
        return np.asarray(prior["mean"]), np.asarray(prior["cov"]), int(prior["samples"])
    cfg = with_training_data(cfg)
    dm, _ = build_datamodule(cfg, instantiate(cfg.player))
    return latent_prior(latent_means(model, dm.train_dataloader(), cfg.max_encode))


def synthesize(cfg: DictConfig) -> dict:
    check_synthesize(cfg)  # every value, before any heavy import or expensive work
    from torch.utils.tensorboard import SummaryWriter

    from bc_lightning.games import action_labels, check_game, n_actions
    from bc_lightning.models import load_imitator
    from bc_lightning.models.shipped import resolve_imitator_path

    game = check_game(cfg.game.name)
    cfg = cfg.copy()
    cfg.ckpt = resolve_imitator_path(str(cfg.ckpt), game)
    model = load_imitator(cfg.ckpt, game=game, n_actions=n_actions(game))
    if not hasattr(model, "decoder"):
        raise ValueError(f"{cfg.ckpt} is a {model.hparams.get('model_name')} imitator; synthetic frames need a "
                         "VAE model (model=combined or model=separate).")
    out = Path(cfg.paths.output_dir)
    log.info("run folder: %s", out)
    rng = np.random.default_rng(cfg.seed)
    d = model.hparams["latent_dim"]
    if cfg.prior == "empirical":
        mu, sigma, encoded = empirical_prior(cfg, model)
    elif cfg.prior == "standard":
        mu, sigma, encoded = np.zeros(d), np.eye(d), 0
    else:
        raise ValueError(f"prior must be 'empirical' or 'standard', got {cfg.prior!r}")
    z = rng.multivariate_normal(mu, sigma, size=int(cfg.samples), method="cholesky" if cfg.prior == "standard" else "eigh")
    frames, probs = decode(model, z)
    meanings = action_labels(game)
    groups = action_groups(meanings)
    tb = SummaryWriter(str(out / "tensorboard" / f"{game}_synthesize"))  # a named run, not "."
    summary = {"game": game, "ckpt": str(cfg.ckpt), "prior": cfg.prior, "samples": int(cfg.samples),
               "encoded": encoded, "groups": {}, "predicted_action_share": {}}
    pred = probs.argmax(1)
    for a, m in enumerate(meanings):
        summary["predicted_action_share"][m] = float((pred == a).mean())
    for g, ids in groups.items():
        score = probs[:, ids].sum(1)
        top = np.argsort(-score, kind="stable")[: cfg.top_k]
        titles = [f"p({g})={score[i]:.2f}\n{meanings[pred[i]]}" for i in top]
        fig = stack_grid(frames[top], titles, out / f"synthetic_{g}.png",
                         f"{game}: top {cfg.top_k} of {cfg.samples} synthetic stacks for '{g}' "
                         f"({'+'.join(meanings[i] for i in ids)})")
        tb.add_figure(f"synthetic/{g}", fig)
        summary["groups"][g] = {"actions": [meanings[i] for i in ids], "top_scores": [float(score[i]) for i in top]}
    std = np.sqrt(np.diag(sigma))
    values = np.linspace(-3, 3, int(cfg.traversal_steps))
    tdir = out / "traversal"
    tdir.mkdir(exist_ok=True)
    for k in range(d):
        zt = np.repeat(mu[None], len(values), 0)
        zt[:, k] = mu[k] + values * std[k]
        f, p = decode(model, zt)
        labels = [meanings[i] for i in p.argmax(1)]
        fig = traversal_figure(f, labels, values, tdir / f"latent_{k:02d}.png", f"{game}: latent {k} over ±3σ")
        tb.add_figure(f"traversal/latent_{k:02d}", fig)
    tb.close()
    (out / "synthesize.json").write_text(json.dumps(summary, indent=2))
    return summary


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="synthesize")
def main(cfg: DictConfig) -> None:
    quiet_console()
    with cli_errors(cfg):
        s = synthesize(cfg)
    print(json.dumps({k: s[k] for k in ("game", "prior", "samples", "encoded")}, indent=1))
    for g, v in s["groups"].items():
        print(f"  {g:6s} {'+'.join(v['actions']):40s} top p = {', '.join(f'{x:.2f}' for x in v['top_scores'])}")
    print(f"images and synthesize.json: {cfg.paths.output_dir} (TensorBoard: tensorboard --logdir "
          f"{Path(cfg.paths.output_dir) / 'tensorboard'})")


if __name__ == "__main__":
    run_cli(main, "synthesize")
