"""The committed run scripts (results/**/*.sh) parse, and the long ones cannot be changed mid-run."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "results").rglob("*.sh"))
# Runs of hours: each body is one brace block that bash reads whole before running it, so an edit
# or a git pull during a run cannot shift what the running script reads next.
LONG = ["results/run_table3_cpu.sh", "results/players/run_players.sh"]


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_run_script_parses(script):
    r = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("name", LONG)
def test_long_run_script_is_read_whole_before_it_runs(name, tmp_path):
    text = (ROOT / name).read_text()
    body = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    start = body.index("{")
    assert body[start - 1].startswith("set -"), "only set options come before the block"
    assert body[-2:] == ["exit", "}"], "the block ends the script, and exit keeps bash from reading on"
    # The property itself, on a copy: rewriting the file mid-run changes nothing in the run.
    demo = tmp_path / "demo.sh"
    demo.write_text("set -eu\n{\nsleep 1\necho original\nexit\n}\n")
    proc = subprocess.Popen(["bash", str(demo)], stdout=subprocess.PIPE, text=True)
    time.sleep(0.3)
    demo.write_text("# a longer first line shifts every later offset\nset -eu\n{\necho edited\nexit\n}\n")
    assert proc.communicate(timeout=10)[0] == "original\n"
