"""The MsPacman sweeps beside the paper's Table II: results/sweep_mspacman/README.md.

    python results/sweep_mspacman/compare.py

Reads each sweep's summary (``<sweep>.csv``, copied here by ``run_sweeps.sh``) and writes one page:
per sweep, its winner and the paper's value of every swept hyperparameter, whether they agree,
the points tied with the winner, how many points failed, and the time its points trained (the
sum of each point's own wall time; ``wall_times.txt`` keeps the invocations' wall clock, which
misses invocations that were killed).
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path

from bc_lightning.paper import HPARAMS

HERE = Path(__file__).resolve().parent
#: sweep -> (model, metric, mode), as in conf/hparams_search/<sweep>.yaml
SWEEPS = {
    "mspacman_combined": ("combined", "val/acc", "max"),
    "mspacman_cnn": ("cnn", "val/acc", "max"),
    "mspacman_separate": ("separate", "val/loss_recon", "min"),
    "mspacman_separate_predictor": ("separate", "val/acc", "max"),
}


def _value(row: dict, metric: str) -> float | None:
    try:
        v = float(row[metric])
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _swept(rows: list[dict]) -> list[str]:
    """The model keys whose values differ between the points: what the sweep varied."""
    values = defaultdict(set)
    for r in rows:
        for o in r["overrides"].split():
            if o.startswith("model.") and "=" in o:
                k, v = o.split("=", 1)
                values[k].add(v)
    return sorted(k for k, v in values.items() if len(v) > 1)


def wall_times() -> dict[str, float]:  # the invocations' wall clock (wall_times.txt)
    """sweep -> seconds over all its invocations (a resumed sweep has several lines)."""
    out: dict[str, float] = defaultdict(float)
    p = HERE / "wall_times.txt"
    if p.is_file():
        for line in p.read_text().splitlines():
            parts = line.split()
            if len(parts) >= 3:
                out[parts[1]] += float(parts[2])
    return out


def _finished_points(name: str) -> int:
    """Points of ``name`` that finished, here (multirun/) or kept in the repository (in_progress/)."""
    root = HERE.parents[1]
    jobs = {p.parent.name for d in (root / "multirun" / "sweep_mspacman", root / "in_progress" / "sweep_mspacman")
            for p in (d / name).glob("*/results.json")}
    return len(jobs)


def sweep_section(name: str, walls: dict[str, float]) -> list[str]:
    model, metric, mode = SWEEPS[name]
    p = HERE / f"{name}.csv"
    if not p.is_file():
        done = _finished_points(name)
        if not done:
            return [f"## {name}", "", "Not run yet.", ""]
        return [f"## {name}", "", f"Unfinished: {done} of its 12 points have run (kept in `in_progress/sweep_mspacman/` "
                "when a session stopped); the summary is written when the last one has.", ""]
    rows = list(csv.DictReader(p.open()))
    ok = [r for r in rows if r["status"] == "ok" and _value(r, metric) is not None]
    failed = len(rows) - len(ok)
    keys = _swept(rows)
    trained = sum(float(r.get("wall_time_s") or 0) for r in rows)
    lines = [f"## {name}", "", f"{len(rows)} points ({failed} failed), optimizing {metric} ({mode}); its points "
             f"trained {trained / 3600:.2f} h in all (one torch thread each, beside the other sweep lane and at times other work, on 2 cores). "
             f"Every point: [{name}.md]({name}.md).", ""]
    if not ok:
        return lines + ["No point finished.", ""]
    best = (min if mode == "min" else max)(ok, key=lambda r: _value(r, metric))
    chosen = dict(o.split("=", 1) for o in best["overrides"].split() if o.startswith("model."))
    lines += ["| hyperparameter | our winner | paper (Table II) | agree |", "|---|---|---|---|"]
    for k in keys:
        ours, paper = float(chosen[k]), HPARAMS[model].get(k.removeprefix("model."))
        agree = "yes" if paper is not None and math.isclose(ours, paper) else "no"
        lines.append(f"| {k} | {ours:g} | {'-' if paper is None else f'{paper:g}'} | {agree} |")
    ties = [r["job"] for r in ok if r is not best and _value(r, metric) == _value(best, metric)]
    tie = (f" Tied with {len(ties)} other point(s) ({', '.join(ties)}): the first in the sweep's order wins."
           if ties else "")
    lines += ["", f"Winner's {metric}: {_value(best, metric):.4f}.{tie}", ""]
    return lines


def main() -> None:
    walls = wall_times()
    md = ["# The paper's MsPacman sweeps (Table II), at budget=sweep_cpu", "",
          "Re-run (resumes after a kill, skipping finished points): `results/sweep_mspacman/run_sweeps.sh`.",
          "Each point: 18 trajectories (paper 300), 8 epochs (paper 20), the embedded MsPacman player; every "
          "point's label names these cuts (conf/budget/sweep_cpu.yaml).", ""]
    for name in SWEEPS:
        md += sweep_section(name, walls)
    (HERE / "README.md").write_text("\n".join(md))
    print(HERE / "README.md")


if __name__ == "__main__":
    main()
