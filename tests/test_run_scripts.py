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


def test_in_progress_keeps_one_resumable_checkpoint_and_restores_only_forward(tmp_path):
    """results/players/in_progress.sh: save keeps the latest checkpoint of a run with its history and
    config, and a README line with the resume command; restore copies it into players_out/ unless
    that holds a checkpoint as far along; drop removes the folder (and the README with the last run)."""
    import json
    import os

    script = ROOT / "results" / "players" / "in_progress.sh"
    run = tmp_path / "players_out" / "MsPacman-qrdqn"
    (run / "checkpoints").mkdir(parents=True)
    (run / "logs" / ".hydra").mkdir(parents=True)
    for n in (50000, 100000):
        (run / "checkpoints" / f"qrdqn_{n}_steps.zip").write_bytes(b"zip %d" % n)
    cmd = "python -m bc_lightning.player game=MsPacman algo=qrdqn steps=1000000"
    (run / "history.jsonl").write_text(json.dumps({"event": "start", "command": cmd, "steps": 0}) + "\n")
    (run / "wall_time_s.txt").write_text("12.5")
    (run / "logs" / ".hydra" / "config.yaml").write_text("algo: qrdqn\n")
    env = {**os.environ, "BC_ROOT": str(tmp_path)}

    def sh(*args):
        return subprocess.run(["bash", str(script), *args], capture_output=True, text=True, env=env, check=False)

    assert sh("save", str(run)).returncode == 0
    kept = tmp_path / "in_progress" / "MsPacman-qrdqn"
    assert [p.name for p in (kept / "checkpoints").iterdir()] == ["qrdqn_100000_steps.zip"]
    assert (kept / "logs" / ".hydra" / "config.yaml").is_file() and (kept / "wall_time_s.txt").read_text() == "12.5"
    line = (tmp_path / "in_progress" / "README.md").read_text().splitlines()[-1]
    assert "100000 steps" in line and f"in_progress.sh restore MsPacman-qrdqn && {cmd}" in line

    import shutil

    shutil.rmtree(tmp_path / "players_out")
    r = sh("restore", "MsPacman-qrdqn")
    assert r.returncode == 0 and "restored" in r.stdout
    assert (run / "checkpoints" / "qrdqn_100000_steps.zip").read_bytes() == b"zip 100000"
    (run / "checkpoints" / "qrdqn_150000_steps.zip").write_bytes(b"newer")
    assert "nothing restored" in sh("restore", "MsPacman-qrdqn").stdout
    assert sh("drop", "MsPacman-qrdqn").returncode == 0 and not (tmp_path / "in_progress").exists()
    bad = sh("restore", "nothing-here")
    assert bad.returncode == 2 and bad.stderr.startswith("error: no in_progress/nothing-here")


def test_a_sweep_keeps_its_finished_points_and_restores_them(tmp_path):
    """results/sweep_mspacman/keep.sh: save keeps each finished point's point.json, results.json and
    .hydra/ (never a checkpoint, never an unfinished point), with a README line; restore puts them
    back where a re-run of the sweep skips them; drop removes the folder and the README."""
    import os

    script = ROOT / "results" / "sweep_mspacman" / "keep.sh"
    live = tmp_path / "multirun" / "sweep_mspacman" / "mspacman_combined"
    for job, done in (("0", True), ("1", False)):
        d = live / job
        (d / ".hydra").mkdir(parents=True)
        (d / "point.json").write_text('{"overrides": ["model.lr=0.001"]}\n')
        (d / ".hydra" / "overrides.yaml").write_text("- model.lr=0.001\n")
        (d / "checkpoints").mkdir()
        (d / "checkpoints" / "last.ckpt").write_bytes(b"x" * 1000)
        if done:
            (d / "results.json").write_text('{"status": "ok"}\n')
    env = {**os.environ, "BC_ROOT": str(tmp_path)}

    def sh(*args):
        return subprocess.run(["bash", str(script), *args], capture_output=True, text=True, env=env, check=False)

    r = sh("save")
    assert r.returncode == 0, r.stderr
    kept = tmp_path / "in_progress" / "sweep_mspacman" / "mspacman_combined"
    assert sorted(p.relative_to(kept).as_posix() for p in kept.rglob("*") if p.is_file()) == [
        "0/.hydra/overrides.yaml", "0/point.json", "0/results.json"]
    readme = (tmp_path / "in_progress" / "README.md").read_text()
    assert "`sweep_mspacman`: 1 finished points kept" in readme and "run_sweeps.sh" in readme
    import shutil

    shutil.rmtree(tmp_path / "multirun")  # a fresh clone
    assert sh("restore").returncode == 0
    assert (live / "0" / "results.json").read_text() == '{"status": "ok"}\n' and not (live / "1").exists()
    assert sh("drop").returncode == 0 and not (tmp_path / "in_progress").exists()
