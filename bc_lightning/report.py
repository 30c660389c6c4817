"""``python -m bc_lightning.report <run or multirun folder>``: Table III from results.json files.

Reads every ``results.json`` below the folder (training runs and evaluate runs), and writes
``table3.md`` and ``table3.csv`` there: game x model, interpolatory and extrapolatory accuracy
(mean ± 2SE), our stacked-frame counts, and the paper's numbers beside ours.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from bc_lightning.models import MODELS
from bc_lightning.paper import TABLE1, TABLE3


def collect(root: Path) -> list[dict]:
    """One row per (game, model) result found below ``root``; later files win on duplicates."""
    rows: dict[tuple[str, str], dict] = {}
    for p in sorted(root.rglob("results.json"), key=lambda q: q.stat().st_mtime):
        try:
            r = json.loads(p.read_text())
        except json.JSONDecodeError:
            continue
        entries = []
        if str(r.get("status", "")).startswith("skipped"):
            entries = [(r.get("model"), {"skipped": r.get("reason", r["status"])}, {})]
        elif "imitators" in r:
            entries = [(v.get("model", n), v, {}) for n, v in r["imitators"].items()]
        elif "model" in r:
            entries = [(r["model"], r, r.get("dataset", {}))]
        for model, v, ds in entries:
            row = {"game": r.get("game"), "model": model, "source": str(p.parent),
                   "player": (r.get("player") or {}).get("name"), "label": r.get("label", "")}
            for c in ("interpolatory", "extrapolatory"):
                if isinstance(v.get(c), dict) and isinstance(v[c].get("clone_score"), dict):
                    # The clone drove: its scores go beside the player's; its agreement, measured on
                    # the clone's own states, never replaces Algorithm 1's.
                    s = v[c]["clone_score"]
                    row[f"{c}_clone_first_life"] = s["first_life_mean"]
                    row[f"{c}_player_first_life"] = s["player_first_life_mean"]
                    row["clone_full_game"] = s["full_game_mean"]
                    row["player_full_game"] = s["player_full_game_mean"]
                    row[f"{c}_imitator_driven_mean"] = 100 * v[c]["mean"]
                    continue
                if isinstance(v.get(c), dict):
                    row[f"{c}_mean"] = 100 * v[c]["mean"]
                    row[f"{c}_se2"] = 100 * v[c]["se2"]
                    row[f"{c}_episodes"] = v[c]["episodes"]
            for k in ("train_samples", "val_samples", "train_trajectories"):
                if k in ds:
                    row[k] = ds[k]
            if "skipped" in v:
                row["skipped"] = v["skipped"]
            if "val_acc_best" in v and v["val_acc_best"] is not None:
                row["val_acc_best"] = 100 * v["val_acc_best"]
            key = (row["game"], model)
            prev = rows.get(key, {})
            # Training and evaluation each name their own departures from the paper; keep both
            # (except the clone-driven evaluation's, which adds scores, not the row's accuracies).
            own = [x for x in (row["label"] or "").split("; ") if x and "eval.driver=imitator" not in x]
            if any("clone_first_life" in k for k in row):
                own = [x for x in own if x in (prev.get("label") or "").split("; ")]
            parts = [x for lab in (prev.get("label"),) if lab for x in lab.split("; ")] + own
            row["label"] = "; ".join(dict.fromkeys(parts))
            rows[key] = {**prev, **{k: x for k, x in row.items() if x is not None}}
    return sorted(rows.values(), key=lambda r: (r["game"], list(MODELS).index(r["model"]) if r["model"] in MODELS else 9))


def _cell(row: dict, c: str) -> str:
    return f"{row[c + '_mean']:.1f} ± {row[c + '_se2']:.1f}" if c + "_mean" in row else "—"


def _clone_cell(row: dict) -> str:
    """The clone's own score beside the player's: first life (interpolatory episodes) / full game."""
    if "interpolatory_clone_first_life" not in row and "clone_full_game" not in row:
        return "—"
    fl = (f"{row['interpolatory_clone_first_life']:.1f} vs {row['interpolatory_player_first_life']:.1f}"
          if "interpolatory_clone_first_life" in row else "—")
    return f"{fl} / {row['clone_full_game']:.1f} vs {row['player_full_game']:.1f}"


def markdown(rows: list[dict]) -> str:
    clone = any("clone_full_game" in r for r in rows)
    head = "| Game | Model | Interp. ours | Interp. paper | Extrap. ours | Extrap. paper | Train/val stacks (ours) | Train/val stacks (paper) | Player |"
    out = [head + (" Clone score vs player (first life / full game) |" if clone else ""),
           "|---|---|---|---|---|---|---|---|---|" + ("---|" if clone else "")]
    skipped = sorted({r["game"] for r in rows if "skipped" in r and "interpolatory_mean" not in r})
    for r in rows:
        if r["game"] in skipped:
            continue
        paper = TABLE3.get(r["game"], {}).get(r["model"])
        t1 = TABLE1.get(r["game"])
        ours_n = f"{r['train_samples']:,} / {r['val_samples']:,}" if "train_samples" in r else "—"
        out.append(
            f"| {r['game']} | {r['model']} | {_cell(r, 'interpolatory')} | {paper[0] if paper else '—'} | "
            f"{_cell(r, 'extrapolatory')} | {paper[1] if paper else '—'} | {ours_n} | "
            f"{f'{t1[0]:,} / {t1[1]:,}' if t1 else '—'} | {r.get('player', '')}{' (reduced: ' + r['label'] + ')' if r.get('label') else ''} |"
            + (f" {_clone_cell(r)} |" if clone else "")
        )
    if skipped:
        out += ["", f"Not run, no player available (nothing was substituted): {', '.join(skipped)}."]
    return "\n".join(out) + "\n"


def fig3(root: Path) -> tuple[Path, Path]:
    """Ending validation accuracy against training trajectories, from a Fig. 3 multirun."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = []
    for p in sorted(root.rglob("results.json")):
        r = json.loads(p.read_text())
        ds = r.get("dataset") or {}
        if r.get("val_acc_final") is not None and "train_trajectories" in ds:
            pts.append((ds["train_trajectories"], ds.get("train_samples"), 100 * r["val_acc_final"],
                        100 * (r.get("val_acc_best") or r["val_acc_final"])))
    if not pts:
        raise FileNotFoundError(f"no training results.json with dataset counts below {root}")
    pts.sort()
    cs = root / "fig3.csv"
    with open(cs, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["train_trajectories", "train_samples", "val_acc_final", "val_acc_best"])
        w.writerows(pts)
    x = [p[0] for p in pts]
    y = [p[2] for p in pts]
    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=120)
    ax.plot(x, y, "o-", label="ours: ending validation accuracy")
    if 240 in x:
        ax.plot([240], [y[x.index(240)]], "r*", ms=14, label="240 trajectories (the paper's split)")
    ax.set_xlabel("training trajectories")
    ax.set_ylabel("validation accuracy (%)")
    ax.set_title("Fig. 3: Breakout, Combined VAE")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    png = root / "fig3.png"
    fig.savefig(png)
    return png, cs


def write_report(root: Path) -> tuple[Path, Path]:
    rows = collect(root)
    if not rows:
        raise FileNotFoundError(f"no results.json below {root}")
    md, cs = root / "table3.md", root / "table3.csv"
    md.write_text(markdown(rows))
    keys = sorted({k for r in rows for k in r})
    with open(cs, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    return md, cs


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="a run folder or a multirun folder")
    ap.add_argument("--fig3", action="store_true", help="plot Fig. 3 (accuracy vs training trajectories) instead")
    args = ap.parse_args(argv)
    try:
        if args.fig3:
            png, cs = fig3(args.folder)
            print(f"wrote {png} and {cs}")
            print(cs.read_text())
            return
        md, _ = write_report(args.folder)
    except FileNotFoundError as e:
        sys.exit(str(e))
    print(md.read_text())


if __name__ == "__main__":
    main()
