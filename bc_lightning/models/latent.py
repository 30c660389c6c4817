"""The latent space of a VAE imitator: latent means, decoding, action groups and their figures.

Used by ``python -m bc_lightning.synthesize`` (Fig. 4), by the end-of-training synthetic frames
callback and by the notebooks. Figures are bare matplotlib Figures (no pyplot state).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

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
    for obs, *_ in loader:  # (obs, action) or (obs, action, distribution)
        mean, _ = model.encoder(model.scale(obs.to(model.device)))
        out.append(mean.double().cpu().numpy())
        n += len(obs)
        if max_samples and n >= max_samples:
            break
    z = np.concatenate(out)
    return z[:max_samples] if max_samples else z


def latent_prior(zm: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The empirical prior of latent means ``zm`` float64 (M, d): (mean (d,), covariance (d, d), M)."""
    return zm.mean(0), np.cov(zm, rowvar=False), len(zm)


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
