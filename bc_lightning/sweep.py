"""A Hydra callback that summarizes a multirun: every point, its metric, and the winner."""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger(__name__)


def summarize_sweep(sweep_dir: Path, metric: str, mode: str = "max") -> tuple[list[dict], dict | None]:
    """Rows ``{job, overrides, <metric>, status}`` for every job folder with a results.json, and the winner."""
    rows = []
    for res_p in sorted(sweep_dir.glob("*/results.json")):
        res = json.loads(res_p.read_text())
        ov_p = res_p.parent / ".hydra" / "overrides.yaml"
        overrides = " ".join(OmegaConf.to_container(OmegaConf.load(ov_p))) if ov_p.is_file() else ""
        value = (res.get("metrics") or {}).get(metric)
        rows.append({"job": res_p.parent.name, "overrides": overrides, metric: value,
                     "status": res.get("status", "ok")})
    scored = [r for r in rows if isinstance(r[metric], (int, float))]
    winner = (max if mode == "max" else min)(scored, key=lambda r: r[metric]) if scored else None
    return rows, winner


def write_sweep_summary(sweep_dir: Path, metric: str, mode: str = "max") -> Path:
    rows, winner = summarize_sweep(sweep_dir, metric, mode)
    md = [f"# Sweep summary: {metric} ({mode})", "", f"| job | overrides | {metric} | status |", "|---|---|---|---|"]
    for r in rows:
        v = r[metric]
        mark = " **(winner)**" if winner is r else ""
        md.append(f"| {r['job']} | `{r['overrides']}` | {v if v is None else f'{v:.5g}'}{mark} | {r['status']} |")
    md += ["", f"Winner: `{winner['overrides']}` with {metric} = {winner[metric]:.5g}" if winner else "No scored point."]
    (sweep_dir / "sweep_summary.md").write_text("\n".join(md) + "\n")
    with open(sweep_dir / "sweep_summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["job", "overrides", metric, "status"])
        w.writeheader()
        w.writerows(rows)
    return sweep_dir / "sweep_summary.md"


class SweepSummary(Callback):
    """Writes ``sweep_summary.md`` and ``.csv`` into the multirun folder when the sweep ends."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        metric = config.get("optimized_metric") or "val/acc"
        path = write_sweep_summary(sweep_dir, metric, config.get("optimized_mode") or "max")
        log.info("sweep summary: %s", path)
