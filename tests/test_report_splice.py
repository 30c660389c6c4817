"""``report --into``: a hand-written page's generated blocks are refreshed and its prose is kept."""

from __future__ import annotations

import subprocess
import sys

import pytest

from bc_lightning.config_checks import ConfigError
from bc_lightning.report import SECTIONS, splice

PAGE = """# My table

Prose before.

<!-- begin report:rows -->
old rows
<!-- end report:rows -->

Prose between, kept.

<!-- begin report:headline -->
<!-- end report:headline -->
"""


def test_splice_replaces_only_what_lies_between_the_markers():
    out = splice(PAGE, {"rows": "| a |\n| b |", "headline": "**Headline** new"})
    assert out == PAGE.replace("old rows", "| a |\n| b |").replace(
        "<!-- begin report:headline -->\n", "<!-- begin report:headline -->\n**Headline** new\n")
    # Refreshing again with the same blocks changes nothing.
    assert splice(out, {"rows": "| a |\n| b |", "headline": "**Headline** new"}) == out


@pytest.mark.parametrize("page", [
    PAGE.replace("<!-- end report:rows -->\n", ""),                       # no end marker
    PAGE + "<!-- begin report:rows -->\n",                                 # twice
    PAGE.replace("<!-- begin report:rows -->", "@").replace("<!-- end report:rows -->", "<!-- begin report:rows -->")
        .replace("@", "<!-- end report:rows -->"),                        # out of order
], ids=["missing", "twice", "reversed"])
def test_a_page_without_one_ordered_marker_pair_is_refused_by_name(page):
    with pytest.raises(ConfigError, match="'<!-- begin report:rows -->'.*'<!-- end report:rows -->'.*rows block"):
        splice(page, {"rows": "x"})


def test_the_sections_are_the_three_the_committed_page_marks():
    assert SECTIONS == ("rows", "headline", "sources")


def test_into_a_missing_page_is_one_line_and_writes_nothing(tmp_path):
    (tmp_path / "run").mkdir()
    r = subprocess.run([sys.executable, "-m", "bc_lightning.report", str(tmp_path / "run"), "--into",
                        str(tmp_path / "nope.md")], capture_output=True, text=True, check=False)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert f"--into {str(tmp_path / 'nope.md')!r} is not a file" in r.stderr
    assert list((tmp_path / "run").iterdir()) == []
