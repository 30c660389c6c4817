"""identify.json, identify.md, the accuracy table, the plots and their TensorBoard copies."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from bc_lightning.recorded_paths import write_record_json


def _figure(width: float, height: float):
    """A bare Figure and its axes: not pyplot, so the user's backend is never switched and no
    figure stays in a global registry (this runs inside library calls and notebooks)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110)
    return fig, fig.subplots()


def accuracy_figure(result: dict):
    """Identification accuracy (%) against steps observed, one line per method, chance dashed."""
    lengths = result["lengths"]
    x = np.arange(len(lengths))
    fig, ax = _figure(6.4, 4.0)
    for m, desc in result["methods"].items():
        ax.plot(x, [100 * result["accuracy"][m][str(n)] for n in lengths], "o-", label=desc, lw=1.5, ms=4)
    ax.axhline(100 * result["chance"], color="k", ls="--", lw=1, label=f"chance 1/{result['K']}")
    ax.set_xticks(x, [str(n) for n in lengths])
    ax.set_xlabel("steps observed")
    ax.set_ylabel("identification accuracy (%)")
    ax.set_ylim(0, 102)
    ax.set_title(f"{result['game']}: who is playing? K = {result['K']}, {result['heldout']['trajectories']} held-out trajectories",
                 fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def matrix_figure(mat, names: list[str], title: str, xlabel: str, ylabel: str, *, normalise: bool, fmt: str = "{:.2f}"):
    """A K x K heat map with its numbers; rows normalised to sum 1 when ``normalise``."""
    m = np.asarray(mat, float)
    if normalise:
        m = m / np.maximum(m.sum(1, keepdims=True), 1e-12)
    k = len(names)
    fig, ax = _figure(3.0 + 0.8 * k, 2.6 + 0.7 * k)
    im = ax.imshow(m, vmin=0, vmax=1, cmap="viridis")
    ax.set_xticks(range(k), names, rotation=45, ha="right", fontsize=7)
    ax.set_yticks(range(k), names, fontsize=7)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=8)
    for i in range(k):
        for j in range(k):
            ax.text(j, i, fmt.format(m[i, j]), ha="center", va="center", fontsize=6,
                    color="black" if m[i, j] > 0.6 else "white")
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    return fig


def markdown(result: dict, names: list[str]) -> str:
    lengths = result["lengths"]
    lines = [f"# Who is playing? {result['game']}, K = {result['K']} players", ""]
    if result.get("label"):
        lines += [f"Departures from the paper's protocol: {result['label']}.", ""]
    lines += ["| player | spec | identity | clone val. acc. | T | held-out trajectories | mean length | data return |",
              "|---|---|---|---|---|---|---|---|"]
    for p in result["players"]:
        va = f"{100 * p['clone_val_acc']:.1f}" if p.get("clone_val_acc") is not None else "—"
        lines.append(f"| {p['name']} | `{p['spec']}` | {p['identity']} | {va} | {p['temperature']:.3g} | "
                     f"{p['heldout_trajectories']} | {p['heldout_mean_length']:.1f} | {p['mean_return_raw']:.2f} |")
    lines += ["", f"Identification accuracy (%) against steps observed ({result['heldout']['trajectories']} held-out "
                  f"trajectories; a trajectory shorter than n counts with all its steps):", "",
              "| method | " + " | ".join(str(n) for n in lengths) + " |", "|---|" + "---|" * len(lengths)]
    for m, desc in result["methods"].items():
        lines.append(f"| {desc} | " + " | ".join(f"{100 * result['accuracy'][m][str(n)]:.1f}" for n in lengths) + " |")
    lines.append("| chance 1/K | " + " | ".join(f"{100 * result['chance']:.1f}" for _ in lengths) + " |")
    owns = [(p["name"], p["own_likelihood"]) for p in result["players"] if p.get("own_likelihood")]
    if owns:
        lines += ["", "Players that sample carry their distribution π in the held-out data: each one's own "
                      "log-likelihood of its selected actions beside its clone's (temperature-scaled), nats per step:",
                  "", "| player | player's own | its clone's | gap |", "|---|---|---|---|"]
        lines += [f"| {n} | {o['player_nats_per_step']:.3f} | {o['clone_nats_per_step']:.3f} | "
                  f"{o['gap_nats_per_step']:.3f} |" for n, o in owns]
    cross = result.get("cross_imitation")
    if cross and cross.get("matrix"):
        lines += ["", "Cross-imitation: Algorithm-1 accuracy (%) of clone k (columns) when player j (rows) drives:", "",
                  "| driver \\ clone | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for n, row in zip(names, cross["matrix"], strict=True):
            lines.append(f"| {n} | " + " | ".join(f"{100 * v:.1f}" for v in row) + " |")
    lines += ["", "Wall times (s): " + ", ".join(f"{k} {v}" for k, v in result["wall_times"].items()), ""]
    return "\n".join(lines)


def write_outputs(result: dict, out_dir: Path, names: list[str], game: str) -> None:
    """Everything a run leaves in its folder (and TensorBoard under ``tensorboard/``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    lengths = result["lengths"]
    with open(out_dir / "accuracy.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", *[str(n) for n in lengths]])
        for m in result["methods"]:
            w.writerow([m, *[f"{result['accuracy'][m][str(n)]:.6f}" for n in lengths]])
        w.writerow(["chance", *[f"{result['chance']:.6f}" for _ in lengths]])
    figs = {"identify/accuracy_vs_length": (accuracy_figure(result), "accuracy.png"),
            "identify/confusion_full": (matrix_figure(result["confusion_full"]["clone_selected"], names,
                                                      "confusion at the full trajectory (clone, selected actions)",
                                                      "predicted", "true player", normalise=True), "confusion.png"),
            "identify/confusion_full_taken": (matrix_figure(result["confusion_full"]["clone_taken"], names,
                                                            "confusion at the full trajectory (clone, taken actions)",
                                                            "predicted", "true player", normalise=True),
                                              "confusion_taken.png")}
    cross = result.get("cross_imitation")
    if cross and cross.get("matrix"):
        figs["identify/cross_imitation"] = (matrix_figure(cross["matrix"], names, "cross-imitation: Algorithm-1 accuracy",
                                                          "clone k", "driver: player j", normalise=False),
                                            "cross_imitation.png")
    for _, (fig, fname) in figs.items():
        fig.savefig(out_dir / fname)
    from torch.utils.tensorboard import SummaryWriter

    # A named run (not "."), as the training's: tensorboard --logdir <run>/tensorboard.
    writer = SummaryWriter(str(out_dir / "tensorboard" / f"{game}_identify"))
    try:
        for tag, (fig, _) in figs.items():
            writer.add_figure(tag, fig, global_step=0)
        for m in result["methods"]:
            for n in lengths:
                if n == "full":
                    writer.add_scalar(f"identify/{m}/acc_full", result["accuracy"][m]["full"], 0)
                else:
                    writer.add_scalar(f"identify/{m}/acc_at_length", result["accuracy"][m][str(n)], int(n))
        writer.add_scalar("identify/chance", result["chance"], 0)
    finally:
        writer.close()
    write_record_json(out_dir / "identify.json", result)
    (out_dir / "identify.md").write_text(markdown(result, names))
