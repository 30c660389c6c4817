"""``report --into``: a hand-written page's generated blocks are refreshed and its prose is kept."""

from __future__ import annotations

import subprocess
import sys

import pytest

from bc_lightning.cli_errors import ConfigError
from bc_lightning.report import SECTIONS, _protocol_summary, refresh_pages, splice
from bc_lightning.results_format import write_results_json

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


def test_blocks_a_page_does_not_mark_are_left_out_and_a_page_marking_none_is_refused():
    assert splice(PAGE, {"rows": "r", "headline": "h", "summary": "s"}) == splice(PAGE, {"rows": "r", "headline": "h"})
    with pytest.raises(ConfigError, match="marks no generated block.*NAME: rows, summary"):
        splice("# prose only\n", {"rows": "r", "summary": "s"})


@pytest.mark.parametrize("page", [
    PAGE.replace("<!-- end report:rows -->\n", ""),                       # no end marker
    PAGE + "<!-- begin report:rows -->\n",                                 # twice
    PAGE.replace("<!-- begin report:rows -->", "@").replace("<!-- end report:rows -->", "<!-- begin report:rows -->")
        .replace("@", "<!-- end report:rows -->"),                        # out of order
], ids=["missing", "twice", "reversed"])
def test_a_page_without_one_ordered_marker_pair_is_refused_by_name(page):
    with pytest.raises(ConfigError, match="'<!-- begin report:rows -->'.*'<!-- end report:rows -->'.*rows block"):
        splice(page, {"rows": "x"})


def test_the_sections_are_those_the_committed_pages_mark():
    assert SECTIONS == ("rows", "headline", "sources", "summary", "stochastic", "offline")


@pytest.mark.parametrize("label, cell", [
    ("trajectories 18 (paper 300); epochs 10 (paper 20); player p (paper: SB2 zoo v1.4 DQN)", "reduced, fp32"),
    ("trajectories 48 (paper 300); precision bf16-mixed (paper fp32); player p (paper: SB2 zoo v1.4 DQN)", "reduced, bf16"),
    ("batch size 64 (paper 32); interpolatory episodes 12 (paper 300); player p (paper: x)", "departs, fp32"),
    ("player p (paper: SB2 zoo v1.4 DQN)", "full sizes, fp32"),
])
def test_the_summary_names_the_protocol_and_precision_from_the_label(label, cell):
    assert _protocol_summary(label) == cell


def test_one_parser_reads_every_label_and_keeps_a_player_phrase_whole():
    from bc_lightning.paper import join_label, label_parts, names_player, player_phrase

    phrase = player_phrase("p", source="named by report")  # holds a "; " inside its parentheses
    label = join_label(["trajectories 18 (paper 300)", phrase, "epochs 10 (paper 20)"])
    assert label_parts(label) == ["trajectories 18 (paper 300)", phrase, "epochs 10 (paper 20)"]
    assert names_player(label) and not names_player("epochs 10 (paper 20)") and not names_player(None)
    assert join_label([]) is None and label_parts(None) == [] and label_parts(join_label([phrase])) == [phrase]


def _evaluation(root, game="Breakout"):
    cond = {"mean": 0.8, "se2": 0.01, "episodes": 300}
    (root / "eval").mkdir(parents=True)
    write_results_json(root / "eval" / "results.json", (
        {"game": game, "player": {"name": "p"}, "label": "player p (paper: SB2 zoo v1.4 DQN)",
         "imitators": {m: {"model": m, "checkpoint": f"/x/{m}/best-epoch01.ckpt", "weights": "best", "epoch": 1,
                           "interpolatory": cond, "extrapolatory": cond} for m in ("combined", "cnn", "separate")}}))


def test_refreshing_two_pages_checks_both_before_writing_either(tmp_path):
    root = tmp_path / "results"
    _evaluation(root)
    good, bad = tmp_path / "good.md", tmp_path / "bad.md"
    good.write_text(PAGE)
    bad.write_text(PAGE.replace("<!-- end report:rows -->", ""))
    with pytest.raises(ConfigError, match="report:rows"):
        refresh_pages(root, [good, bad])
    assert good.read_text() == PAGE and not (root / "table3.csv").exists()
    cs = refresh_pages(root, [good])
    text = good.read_text()
    assert "| Breakout | combined | best | 80.0 ± 1.0 | 85.8 |" in text and "Prose between, kept." in text
    assert "**Headline**" in text and cs.is_file() and not (root / "table3.md").exists()


@pytest.mark.slow
def test_into_a_missing_page_is_one_line_and_writes_nothing(tmp_path):
    (tmp_path / "run").mkdir()
    r = subprocess.run([sys.executable, "-m", "bc_lightning.report", str(tmp_path / "run"), "--into",
                        str(tmp_path / "nope.md")], capture_output=True, text=True, check=False)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert f"--into {str(tmp_path / 'nope.md')!r} is not a file" in r.stderr
    assert list((tmp_path / "run").iterdir()) == []


def test_the_summary_shows_a_dash_for_a_condition_that_was_not_evaluated():
    from bc_lightning.report import _summary_lines

    rows = [{"game": "Pong", "model": "combined", "interpolatory_mean": 98.0, "label": ""},
            {"game": "Pong", "model": "cnn", "interpolatory_mean": 97.5, "extrapolatory_mean": 96.0, "label": ""}]
    line = next(x for x in _summary_lines(rows, {"games": []}) if x.startswith("| Pong"))
    assert "98.0 / —" in line and "97.5 / 96.0" in line and "nan" not in line
