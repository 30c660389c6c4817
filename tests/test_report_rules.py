"""Which evaluations ``report`` makes its rows of: what ``train`` writes is reported (its final
weights, said so), and a multirun's row is its winner by the optimized metric, not job 0."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from bc_lightning.report import collect, main

RESULTS = Path(__file__).resolve().parents[1] / "results" / "table3_pong"


def _train_results(val_acc: float, job: str) -> dict:
    """A training run's results.json as ``train`` writes it: the end-of-fit evaluation of the final weights."""
    run = json.loads((RESULTS / "combined" / "results.json").read_text())
    ev = json.loads((RESULTS / "evaluate" / "results.json").read_text())["imitators"]["combined"]
    for c in ("interpolatory", "extrapolatory"):
        run[c] = {**{k: v for k, v in ev[c].items() if k != "weights"}, "weights": "final",
                  "mean": ev[c]["mean"] - (0.0 if job == "1" else 0.1)}
    run["metrics"] = {**run.get("metrics", {}), "val/acc": val_acc}
    run["optimized"] = {"metric": "val/acc", "mode": "max", "value": val_acc}
    return run


def _multirun(tmp_path: Path, accs: dict[str, float]) -> Path:
    root = tmp_path / "multirun"
    for job, acc in accs.items():
        (root / job).mkdir(parents=True)
        (root / job / "results.json").write_text(json.dumps(_train_results(acc, job)))  # a committed file's format_version
    return root


@pytest.mark.skipif(not RESULTS.is_dir(), reason="needs the committed Pong results")
def test_report_reports_what_train_writes_and_says_which_weights(tmp_path, capsys):
    root = _multirun(tmp_path, {"0": 0.5})
    main([str(root / "0")])  # the default: best where evaluated, else final; no exit 2
    out = capsys.readouterr().out
    assert "| final |" in out, "the row says it scored the final weights"
    assert f"wrote {root / '0' / 'table3.md'} and {root / '0' / 'table3.csv'}" in out
    with pytest.raises(SystemExit) as e:
        main([str(root / "0"), "--weights", "best"])
    assert e.value.code == 2


@pytest.mark.skipif(not RESULTS.is_dir(), reason="needs the committed Pong results")
def test_a_multirun_row_is_the_winner_by_the_optimized_metric(tmp_path):
    root = _multirun(tmp_path, {"0": 0.70, "1": 0.80, "2": 0.75})
    rows, warns = collect(root, "any")
    assert len(rows) == 1 and rows[0]["train_source"] == "1/results.json", rows[0]["train_source"]
    assert any("1/results.json was chosen" in w for w in warns)
