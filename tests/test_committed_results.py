"""The committed Table III is what ``report`` makes of the committed results.json files.

``results/table3.md`` is prose written by hand around generated blocks, each between
``<!-- begin report:NAME -->`` and ``<!-- end report:NAME -->`` markers (the rows and their
departure notes; the headline and the difficulty table; the source files). This test rebuilds the
report from the ``results/table3_<game>/`` folders alone, refreshes a copy of the page with it,
and checks that the copy and the CSV are byte for byte the committed ones, so no number in them
can drift from its source file. ``python -m bc_lightning.report results --into results/table3.md --into README.md``
refreshes the committed pages the same way (the README shows the compact summary block).
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from bc_lightning.report import refresh_pages

RESULTS = Path(__file__).resolve().parents[1] / "results"


def test_committed_table3_is_what_report_makes_of_the_committed_results(tmp_path):
    folders = sorted(RESULTS.glob("table3_*/"))
    if not folders:
        pytest.skip("no committed Table III results")
    root = tmp_path / "results"
    for f in folders:
        shutil.copytree(f, root / f.name)
    pages = [tmp_path / "table3.md", tmp_path / "README.md"]
    shutil.copy(RESULTS / "table3.md", pages[0])
    shutil.copy(RESULTS.parent / "README.md", pages[1])
    cs = refresh_pages(root, pages)
    assert cs.read_text() == (RESULTS / "table3.csv").read_text()
    fix = "python -m bc_lightning.report results --into results/table3.md --into README.md"
    assert pages[0].read_text() == (RESULTS / "table3.md").read_text(), (
        f"a generated block of results/table3.md differs from what report makes of the committed results: {fix}")
    assert pages[1].read_text() == (RESULTS.parent / "README.md").read_text(), (
        f"the README's Table III summary differs from what report makes of the committed results: {fix}")


def test_every_committed_results_file_has_this_format_version():
    """The report reads only the current format; no committed file may need a regeneration."""
    from bc_lightning.results_format import RESULTS_FORMAT_VERSION, format_problem

    files = sorted(RESULTS.glob("**/results.json"))
    assert files
    bad = {str(p.relative_to(RESULTS)): format_problem(json.loads(p.read_text())) for p in files}
    assert not {k: v for k, v in bad.items() if v}, f"not format_version {RESULTS_FORMAT_VERSION}"
