"""Sweeps: a point that fails alone, finished points skipped on a re-run, and the summary.

* :func:`failed_point` turns a point's own failure (a diverging loss, a non-finite metric) into a
  ``results.json`` with ``status: failed`` and its reason, so that the multirun goes on, as Optuna
  does with a FAILED trial.
* :func:`finished_point` lets a re-run of the same sweep command, in the same sweep folder, skip
  the points that finished (or failed) and resume the one that was killed.
* :class:`SweepSummary` writes ``sweep_summary.md`` / ``.csv`` when the multirun ends: every point,
  its metric and wall time, the winner, and the paper's Table II value beside it.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from bc_lightning.results_format import write_results_json
from bc_lightning.recorded_paths import read_results_json

log = logging.getLogger(__name__)


#: The file each sweep point writes first: the overrides it was started with, so that a re-run in
#: the same sweep folder never mistakes one point's folder for another's.
POINT_FILE = "point.json"


def in_multirun() -> bool:
    """Whether this process runs a point of a Hydra multirun."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    try:
        return HydraConfig.get().mode == RunMode.MULTIRUN
    except ValueError:  # train(cfg) called without Hydra's app (tests, notebooks)
        return False


def point_overrides() -> list[str]:
    """This point's task overrides (the sweep's values included), as Hydra gives them."""
    from hydra.core.hydra_config import HydraConfig

    return list(HydraConfig.get().overrides.task)


class SweepPointMismatch(ValueError):
    """A sweep folder's job folder holds another point than the one asked for."""


def claim_point(out_dir: Path, overrides: list[str]) -> None:
    """Write ``point.json`` in a new point's folder, or check that an existing one is this point."""
    p = out_dir / POINT_FILE
    if p.is_file():
        had = json.loads(p.read_text()).get("overrides")
        if had != overrides:
            old, new = [o for o in had or [] if o not in overrides], [o for o in overrides if o not in (had or [])]
            raise SweepPointMismatch(
                f"{out_dir} holds another sweep point ({' '.join(old) or 'other order'}, not {' '.join(new) or '-'}): "
                "the sweep's grid or overrides changed. Run it in a new folder (hydra.sweep.dir=<new folder>).")
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({"overrides": overrides}) + "\n")
    tmp.replace(p)


def finished_point(out_dir: Path) -> dict | None:
    """The point's results when it already ran to its end (``ok`` or ``failed``), else None."""
    p = out_dir / "results.json"
    if not (out_dir / POINT_FILE).is_file() or not p.is_file():
        return None
    try:
        res = read_results_json(p)
    except json.JSONDecodeError:
        return None
    return res if res.get("status", "ok") in ("ok", "failed") else None


def point_failure(exc: BaseException) -> str | None:
    """The reason a point failed on its own hyperparameters (divergence), or None for any other error.

    Only these are recorded and stepped over; a bad config, a missing file or a bug still stops the
    sweep, since every later point would meet it too.
    """
    if isinstance(exc, FloatingPointError):
        return str(exc)
    return None


def failed_point(out_dir: Path, game: str, model: str, reason: str, wall_time_s: float) -> dict:
    """Write and return the results.json of a point that failed on its own: ``status: failed``."""
    res = {"game": game, "model": model, "status": "failed", "reason": reason, "metrics": {},
           "wall_time_s": round(wall_time_s, 1)}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_results_json(out_dir / "results.json", res)
    log.warning("sweep point failed (recorded, the sweep goes on): %s", reason)
    return res


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def summarize_sweep(sweep_dir: Path, metric: str, mode: str = "max") -> tuple[list[dict], dict | None]:
    """Rows ``{job, overrides, <metric>, status, wall_time_s}`` for every job folder with a
    results.json, and the winner (the best finite metric of a point that did not fail)."""
    rows = []
    for res_p in sorted(sweep_dir.glob("*/results.json"), key=lambda q: _job_order(q.parent.name)):
        res = json.loads(res_p.read_text())
        overrides = " ".join(_overrides_of(res_p.parent))
        value = (res.get("metrics") or {}).get(metric)
        status = res.get("status", "ok")
        if status == "ok" and not _finite(value):
            status = f"failed: {metric} is {value}"
        elif status == "failed":
            status = f"failed: {res.get('reason', '?')}"
        rows.append({"job": res_p.parent.name, "overrides": overrides, metric: value, "status": status,
                     "wall_time_s": res.get("wall_time_s")})
    scored = [r for r in rows if r["status"] == "ok" and _finite(r[metric])]
    winner = (max if mode == "max" else min)(scored, key=lambda r: r[metric]) if scored else None
    return rows, winner


def _overrides_of(job_dir: Path) -> list[str]:
    """A point's overrides: its point.json (what it ran with), else Hydra's ``.hydra/overrides.yaml``
    (which a later, refused re-run with another grid overwrites before the point can refuse it)."""
    point = job_dir / POINT_FILE
    if point.is_file():
        return list(json.loads(point.read_text()).get("overrides") or [])
    ov_p = job_dir / ".hydra" / "overrides.yaml"
    return list(OmegaConf.to_container(OmegaConf.load(ov_p))) if ov_p.is_file() else []


def _job_order(name: str) -> tuple[int, str]:
    head = name.split("_", 1)[0]
    return (int(head), name) if head.isdigit() else (1 << 30, name)


def paper_value(overrides: str, model: str | None) -> str:
    """The paper's Table II values of the keys a point sweeps, e.g. ``model.lr=0.001 model.l2=0.01``."""
    from bc_lightning.paper import HPARAMS

    table = HPARAMS.get(model or "", {})
    keys = [o.split("=", 1)[0] for o in overrides.split() if o.startswith("model.")]
    vals = [f"{k}={table[k.removeprefix('model.')]:g}" for k in keys if k.removeprefix("model.") in table]
    return " ".join(vals) or "-"


def write_sweep_summary(sweep_dir: Path, metric: str, mode: str = "max", model: str | None = None) -> Path:
    """``sweep_summary.md`` and ``.csv`` in ``sweep_dir``; written whatever the points' outcomes."""
    rows, winner = summarize_sweep(sweep_dir, metric, mode)
    # The overrides every point shares are said once; each row shows what it sweeps.
    common = [o for o in (rows[0]["overrides"].split() if rows else []) if all(o in r["overrides"].split() for r in rows)]
    md = [f"# Sweep summary: {metric} ({mode})", "", f"Every point: `{' '.join(common) or '-'}`", "",
          f"| job | point | {metric} | status | wall time (min) |", "|---|---|---|---|---|"]
    for r in rows:
        v = r[metric]
        mark = " **(winner)**" if winner is r else ""
        shown = f"{v:.5g}" if isinstance(v, (int, float)) else "-"
        wall = f"{r['wall_time_s'] / 60:.1f}" if _finite(r["wall_time_s"]) else "-"
        own = " ".join(o for o in r["overrides"].split() if o not in common) or "-"
        md.append(f"| {r['job']} | `{own}` | {shown}{mark} | {r['status']} | {wall} |")
    total = sum(r["wall_time_s"] for r in rows if _finite(r["wall_time_s"]))
    failed = sum(r["status"] != "ok" for r in rows)
    md += ["", f"{len(rows)} points ({failed} failed), {total / 3600:.2f} h of training in all."]
    if winner:
        own = " ".join(o for o in winner["overrides"].split() if o not in common) or "-"
        md.append(f"Winner: `{own}` with {metric} = {winner[metric]:.5g}; the paper's Table II: "
                  f"`{paper_value(winner['overrides'], model)}`.")
    else:
        md.append("No scored point.")
    (sweep_dir / "sweep_summary.md").write_text("\n".join(md) + "\n")
    with open(sweep_dir / "sweep_summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["job", "overrides", metric, "status", "wall_time_s"])
        w.writeheader()
        w.writerows(rows)
    return sweep_dir / "sweep_summary.md"


class SweepSummary(Callback):
    """Writes ``sweep_summary.md`` and ``.csv`` into the multirun folder when the sweep ends."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        metric = config.get("optimized_metric") or "val/acc"
        model = OmegaConf.select(config, "hydra.runtime.choices.model", default=None)
        path = write_sweep_summary(sweep_dir, metric, config.get("optimized_mode") or "max", model=model)
        log.info("sweep summary: %s", path)
