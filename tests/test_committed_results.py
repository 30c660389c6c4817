"""The committed Table III is what ``report`` makes of the committed results.json files.

``results/table3.md`` and ``table3.csv`` are edited by hand around generated blocks (the prose
per game). This test rebuilds the report from the ``results/table3_<game>/`` folders alone and
checks that its generated blocks (the rows and their departure notes, the headline and the
difficulty table) and the CSV are unchanged, so no number in them can drift from its source file.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from bc_lightning.report import write_report

RESULTS = Path(__file__).resolve().parents[1] / "results"


def test_committed_table3_is_what_report_makes_of_the_committed_results(tmp_path):
    folders = sorted(RESULTS.glob("table3_*/"))
    if not folders:
        pytest.skip("no committed Table III results")
    root = tmp_path / "results"
    for f in folders:
        shutil.copytree(f, root / f.name)
    md, cs = write_report(root)
    assert cs.read_text() == (RESULTS / "table3.csv").read_text()
    fresh = md.read_text()
    committed = (RESULTS / "table3.md").read_text()
    head = fresh[fresh.index("| Game | Model |"):fresh.index("\n**Headline**")].strip()
    assert head in committed, "the rows or their departure notes differ from the committed results"
    headline = fresh[fresh.index("**Headline**"):fresh.index("\\* pooled")]
    assert headline in committed, "the headline or the difficulty table differs from the committed results"
