"""Results files name no machine's folders (bc_lightning.recorded_paths), and the committed ones hold none."""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

from bc_lightning.recorded_paths import (
    PACKAGE_DIR,
    portable_path,
    portable_record,
    read_results_json,
    resolve_recorded_path,
    write_record_json,
)

REPO = Path(__file__).resolve().parents[1]


def test_each_kind_of_path_is_recorded_machine_free_and_resolves_back(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = tmp_path / "outputs" / "Pong" / "evaluate"
    sibling = tmp_path / "outputs" / "Pong" / "combined" / "checkpoints" / "best-epoch08.ckpt"
    embedded = PACKAGE_DIR / "players" / "embedded" / "Pong.zip"
    cache = Path.home() / ".cache" / "bc_lightning" / "datasets" / "Pong-x"
    elsewhere = Path("/scratch-that-is-not-home/d")
    want = {run / "checkpoints" / "last.ckpt": "checkpoints/last.ckpt",
            sibling: "../combined/checkpoints/best-epoch08.ckpt",
            embedded: "bc_lightning/players/embedded/Pong.zip",
            cache: "~/.cache/bc_lightning/datasets/Pong-x",
            elsewhere: "/scratch-that-is-not-home/d"}
    for path, recorded in want.items():
        assert portable_path(path, run) == recorded, path
        assert resolve_recorded_path(recorded, run) == os.path.normpath(path), recorded
    # A run folder outside the working directory still records its own files relative to itself.
    far = Path("/far-away-run")
    assert portable_path(far / "checkpoints" / "last.ckpt", far) == "checkpoints/last.ckpt"


def test_a_written_results_file_holds_relative_paths_and_reads_back_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = tmp_path / "outputs" / "eval"
    run.mkdir(parents=True)
    ckpt = str(tmp_path / "outputs" / "cnn" / "checkpoints" / "best.ckpt")
    rec = {"label": "trajectories 18 (paper 300)", "checkpoints": {"best": str(run / "checkpoints" / "b.ckpt")},
           "imitators": {"cnn": {"checkpoint": ckpt, "model": "cnn"}}, "ids": ["/x-not-a-path-in-a-list"]}
    write_record_json(run / "results.json", rec)
    raw = json.loads((run / "results.json").read_text())
    assert raw["checkpoints"]["best"] == "checkpoints/b.ckpt" and raw["label"] == rec["label"]
    assert raw["imitators"]["cnn"]["checkpoint"] == "../cnn/checkpoints/best.ckpt"
    assert not (run / "results.json.tmp").exists()
    back = read_results_json(run / "results.json")
    assert back["checkpoints"]["best"] == str(run / "checkpoints" / "b.ckpt")
    assert back["imitators"]["cnn"]["checkpoint"] == ckpt
    assert portable_record({"n": 3, "s": "relative/x"}, run) == {"n": 3, "s": "relative/x"}


#: The first folders of the machines' absolute paths, as they appear in a text file.
_MACHINE_PATH = re.compile(r"(?<![\w.~/:-])/(?:root|home|work|tmp|Users|mnt|scratch|var|opt|data)/")


def _strings(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _strings(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _strings(v)
    elif isinstance(obj, str):
        yield obj


def test_no_committed_result_names_an_absolute_path():
    results = REPO / "results"
    if not results.is_dir():
        pytest.skip("no committed results")
    bad = []
    for p in sorted(results.rglob("*")):
        if not p.is_file() or p.suffix not in (".json", ".md", ".csv", ".txt", ".sh"):
            continue
        text = p.read_text(errors="replace")
        if p.suffix == ".json":
            bad += [f"{p.relative_to(REPO)}: {s}" for s in _strings(json.loads(text))
                    if os.path.isabs(s) or s.startswith("file:/")]
        bad += [f"{p.relative_to(REPO)}:{i}: {line.strip()[:120]}" for i, line in enumerate(text.splitlines(), 1)
                if _MACHINE_PATH.search(line)]
    assert not bad, "committed results name machine paths (write them relative):\n" + "\n".join(bad[:20])
