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
import torch
from omegaconf import DictConfig

from bc_lightning import conf_dir
from bc_lightning.config_checks import check_synthesize, cli_errors, run_cli
from bc_lightning.console import quiet_console

log = logging.getLogger(__name__)

DIRECTIONS = ("LEFT", "RIGHT", "UP", "DOWN")


def action_groups(meanings: list[str]) -> dict[str, list[int]]:
    """Groups of action ids by what they do, from the game's action meanings.

    ``left`` = every action whose meaning contains LEFT (LEFT, UPLEFT, DOWNLEFT, LEFTFIRE, ...),
    likewise right/up/down and fire; ``noop`` = NOOP. Empty groups are dropped, so this works
    for every game's minimal action set.
    """
    groups = {d.lower(): [i for i, m in enumerate(meanings) if d in m] for d in DIRECTIONS}
    groups["fire"] = [i for i, m in enumerate(meanings) if "FIRE" in m]
    groups["noop"] = [i for i, m in enumerate(meanings) if m == "NOOP"]
    return {k: v for k, v in groups.items() if v}


@torch.no_grad()
def latent_means(model, loader, max_samples: int | None) -> np.ndarray:
    """z_mean of training stacks: float64 (M, latent_dim)."""
    model.eval()
    out, n = [], 0
    for obs, _ in loader:
        mean, _ = model.encoder(model.scale(obs.to(model.device)))
        out.append(mean.double().cpu().numpy())
        n += len(obs)
        if max_samples and n >= max_samples:
            break
    z = np.concatenate(out)
    return z[:max_samples] if max_samples else z


@torch.no_grad()
def decode(model, z: np.ndarray, batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Latents (N, d) -> (frames float32 (N, 4, 84, 84) in [0, 1], action probabilities (N, n_actions))."""
    frames, probs = [], []
    for i in range(0, len(z), batch):
        zt = torch.as_tensor(z[i:i + batch], dtype=torch.float32, device=model.device)
        frames.append(torch.sigmoid(model.decoder(zt)).cpu().numpy())
        probs.append(torch.softmax(model.predictor(zt), dim=1).cpu().numpy())
    return np.concatenate(frames), np.concatenate(probs)


def stack_grid(frames: np.ndarray, titles: list[str], path: Path, suptitle: str):
    """One row per stack, its 4 frames (oldest first) side by side; saves a PNG, returns the figure."""
    from matplotlib.figure import Figure  # not pyplot: no backend switch, no global figure registry

    n = len(frames)
    fig = Figure(figsize=(6, 1.6 * n + 0.4), dpi=100)
    axes = fig.subplots(n, 4, squeeze=False)
    for r in range(n):
        for c in range(4):
            ax = axes[r, c]
            ax.imshow(frames[r, c], cmap="gray", vmin=0, vmax=1)
            ax.set_xticks([])
            ax.set_yticks([])
            if c == 0:
                ax.set_ylabel(titles[r], fontsize=7)
            if r == 0:
                ax.set_title(f"frame t-{3 - c}" if c < 3 else "frame t", fontsize=7)
    fig.suptitle(suptitle, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return fig


def traversal_figure(frames: np.ndarray, labels: list[str], values: np.ndarray, path: Path, title: str):
    """One latent's sweep: the newest decoded frame at each value, annotated with the predicted action."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1.3 * len(frames), 1.9), dpi=100)
    axes = fig.subplots(1, len(frames), squeeze=False)
    for k, ax in enumerate(axes[0]):
        ax.imshow(frames[k, -1], cmap="gray", vmin=0, vmax=1)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{values[k]:+.1f}σ\n{labels[k]}", fontsize=6)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    return fig


def synthetic_frames_figure(model, loader, meanings: list[str], path: Path, *, samples: int = 200, top_k: int = 2,
                            max_encode: int = 2000, seed: int = 0):
    """A small Fig. 4: latents from N(mu, Sigma) of the loader's latent means, decoded; for each
    action group the ``top_k`` stacks the predictor rates most likely. Saves a PNG, returns the figure."""
    zm = latent_means(model, loader, max_encode)
    rng = np.random.default_rng(seed)
    z = rng.multivariate_normal(zm.mean(0), np.cov(zm, rowvar=False), size=samples, method="eigh")
    frames, probs = decode(model, z)
    pred = probs.argmax(1)
    rows, titles = [], []
    for g, ids in action_groups(meanings).items():
        score = probs[:, ids].sum(1)
        for i in np.argsort(-score, kind="stable")[:top_k]:
            rows.append(frames[i])
            titles.append(f"{g}: p={score[i]:.2f}\n{meanings[pred[i]]}")
    return stack_grid(np.stack(rows), titles, path, f"synthetic stacks, top {top_k} of {samples} per action group")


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
        for key in ("data", "player"):
            if key not in given and key in run:
                cfg[key] = run[key]
        if "paths" not in given and "cache_dir" in run.get("paths", {}):
            cfg.paths.cache_dir = run.paths.cache_dir  # where that run found its dataset
        log.info("data and player of the training run: %s", run_cfg)
    else:
        log.warning("%s is not inside a run folder (no %s): using the configured data (data.protocol.trajectories=%s)",
                    cfg.ckpt, run_cfg, cfg.data.protocol.trajectories)
    return cfg


def synthesize(cfg: DictConfig) -> dict:
    check_synthesize(cfg)  # every value, before any heavy import or expensive work
    from hydra.utils import instantiate
    from torch.utils.tensorboard import SummaryWriter

    from bc_lightning.games import action_labels, check_game, n_actions
    from bc_lightning.models import load_imitator
    from bc_lightning.data.datamodule_factory import build_datamodule

    game = check_game(cfg.game.name)
    model = load_imitator(cfg.ckpt, game=game, n_actions=n_actions(game))
    if not hasattr(model, "decoder"):
        raise ValueError(f"{cfg.ckpt} is a {model.hparams.get('model_name')} imitator; synthetic frames need a "
                         "VAE model (model=combined or model=separate).")
    out = Path(cfg.paths.output_dir)
    log.info("run folder: %s", out)
    rng = np.random.default_rng(cfg.seed)
    d = model.hparams["latent_dim"]
    if cfg.prior == "empirical":
        cfg = with_training_data(cfg)
        player = instantiate(cfg.player)
        dm, _ = build_datamodule(cfg, player)
        zm = latent_means(model, dm.train_dataloader(), cfg.max_encode)
        mu, sigma = zm.mean(0), np.cov(zm, rowvar=False)
    elif cfg.prior == "standard":
        mu, sigma, zm = np.zeros(d), np.eye(d), np.zeros((0, d))
    else:
        raise ValueError(f"prior must be 'empirical' or 'standard', got {cfg.prior!r}")
    z = rng.multivariate_normal(mu, sigma, size=int(cfg.samples), method="cholesky" if cfg.prior == "standard" else "eigh")
    frames, probs = decode(model, z)
    meanings = action_labels(game)
    groups = action_groups(meanings)
    tb = SummaryWriter(str(out / "tensorboard"))
    summary = {"game": game, "ckpt": str(cfg.ckpt), "prior": cfg.prior, "samples": int(cfg.samples),
               "encoded": len(zm), "groups": {}, "predicted_action_share": {}}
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
