"""results/run_table3_cpu.sh's schedule, with a stand-in `python` that logs each run instead of running it.

The runs themselves are tested elsewhere; here only the order matters: what waits for what, that no
more than two runs share the two cores, and that several games overlap (lane A starts the next
game while lane B finishes this one).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "results" / "run_table3_cpu.sh"

# Stands in for `python` on PATH. `python -c` (the script reading a results.json) goes to the real
# interpreter; `python -m bc_lightning.<cmd> ...` logs its start and end, and a training or an
# evaluation writes the results.json the script looks for.
FAKE = '''#!{python}
import json, os, sys, time
if sys.argv[1] == "-c":
    os.execv({python!r}, [{python!r}] + sys.argv[1:])
cmd = sys.argv[2].split(".")[-1]
kv = dict(a.split("=", 1) for a in sys.argv[3:] if "=" in a)
what = " ".join([cmd, kv.get("game", "-"), kv.get("model", "-")])
if cmd == "evaluate" and kv.get("eval.driver") == "imitator":
    what = " ".join([cmd, kv["game"], "clone_drives"])
if cmd == "report":
    what = " ".join([cmd, os.path.basename(sys.argv[3]), "-"])
def log(event):
    with open(os.environ["FAKE_LOG"], "a") as f:
        f.write(f"{{event}} {{time.monotonic_ns()}} {{what}} {{kv.get('ckpt_path', '-')}}\\n")
log("start")
if what == os.environ.get("FAKE_FAIL"):
    log("fail")
    sys.exit("fake failure")
time.sleep(float(os.environ.get("FAKE_SECONDS_" + kv.get("model", cmd), "0.05")))
if cmd in ("train", "evaluate"):
    run = kv["hydra.run.dir"]
    os.makedirs(run, exist_ok=True)
    with open(os.path.join(run, "results.json"), "w") as f:
        json.dump({{"checkpoints": {{"best": run + "/best.ckpt", "last": run + "/last.ckpt"}}}}, f)
log("end")
'''


def _run(tmp_path: Path, *games: str, **env: str) -> tuple[subprocess.CompletedProcess, list[tuple]]:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    fake = bin_dir / "python"
    fake.write_text(FAKE.format(python=sys.executable))
    fake.chmod(0o755)
    log = tmp_path / "runs.log"
    log.write_text("")
    full_env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}", "FAKE_LOG": str(log), **env}
    full_env.pop("OUT", None)
    full_env.update(env)
    r = subprocess.run(["bash", str(SCRIPT), *games], cwd=tmp_path, env=full_env, capture_output=True,
                       text=True, timeout=120, check=False)
    events = []
    for line in log.read_text().splitlines():
        event, t, cmd, game, model, resume = line.split()
        events.append((event, int(t), f"{cmd} {game} {model}", resume))
    return r, events


def _time(events: list[tuple], event: str, what: str) -> int:
    (t,) = [t for e, t, w, _ in events if e == event and w == what]
    return t


@pytest.mark.slow
def test_two_games_run_as_a_pipeline_in_two_lanes(tmp_path):
    r, events = _run(tmp_path, "BeamRider", "Pong", FAKE_SECONDS_separate="2.0", FAKE_SECONDS_combined="0.3")
    assert r.returncode == 0, r.stderr
    for game in ("BeamRider", "Pong"):
        start = {m: _time(events, "start", f"train {game} {m}") for m in ("combined", "cnn", "separate")}
        end = {m: _time(events, "end", f"train {game} {m}") for m in ("combined", "cnn", "separate")}
        generated = _time(events, "end", f"generate {game} -")
        assert generated < start["combined"] and generated < start["separate"]
        assert end["combined"] < start["cnn"]
        evaluated = _time(events, "start", f"evaluate {game} -")
        assert max(end.values()) < evaluated
        assert _time(events, "end", f"evaluate {game} -") < _time(events, "start", f"evaluate {game} clone_drives")
        assert _time(events, "end", f"evaluate {game} clone_drives") < _time(events, "start", f"report {game} -")
    # The point of the pipeline: Pong's lane A starts while BeamRider's Separate VAE still trains.
    assert _time(events, "start", "train Pong combined") < _time(events, "end", "train BeamRider separate")
    # Never more than the two lanes at once.
    running = peak = 0
    for event, _, _, _ in sorted(events, key=lambda e: e[1]):
        running += {"start": 1, "end": -1, "fail": -1}[event]
        peak = max(peak, running)
    assert peak == 2
    assert (tmp_path / "outputs/table3_cpu/Pong/clone_drives/results.json").is_file()


@pytest.mark.slow
def test_one_lane_runs_one_step_at_a_time_game_by_game_and_every_step(tmp_path):
    r, events = _run(tmp_path, "BeamRider", "Pong", LANES="1")
    assert r.returncode == 0, r.stderr
    running = peak = 0
    for event, _, _, _ in sorted(events, key=lambda e: e[1]):
        running += {"start": 1, "end": -1, "fail": -1}[event]
        peak = max(peak, running)
    assert peak == 1
    # A whole game, then the next.
    assert _time(events, "end", "report BeamRider -") < _time(events, "start", "generate Pong -")
    # The same runs as with two lanes, only in another order.
    (tmp_path / "two").mkdir()
    _, two_lanes = _run(tmp_path / "two", "BeamRider", "Pong")
    assert sorted(w for e, _, w, _ in events if e == "end") == sorted(w for e, _, w, _ in two_lanes if e == "end")


def test_a_lane_count_other_than_one_or_two_is_refused_before_any_run(tmp_path):
    r, events = _run(tmp_path, "Pong", LANES="3")
    assert r.returncode == 2 and events == []
    assert r.stderr.strip() == "LANES=3: give 1 (one run at a time, beside other work) or 2 (the default)"


def test_a_rerun_repeats_no_finished_step_and_resumes_a_stopped_training(tmp_path):
    r, _ = _run(tmp_path, "Qbert")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "outputs/table3_cpu/Qbert"
    (out / "cnn/results.json").unlink()
    (out / "cnn/checkpoints").mkdir(parents=True)
    (out / "cnn/checkpoints/last.ckpt").write_bytes(b"")
    (out / "evaluate/results.json").unlink()
    r, events = _run(tmp_path, "Qbert")
    assert r.returncode == 0, r.stderr
    started = [(w, resume) for e, _, w, resume in events if e == "start"]
    assert started == [("generate Qbert -", "-"), ("train Qbert cnn", "last"), ("evaluate Qbert -", "-"),
                       ("report Qbert -", "-")]


def test_when_lane_a_fails_lane_b_finishes_what_it_was_given_and_the_script_fails(tmp_path):
    r, events = _run(tmp_path, "BeamRider", "Pong", FAKE_FAIL="train Pong combined")
    assert r.returncode != 0
    assert "fake failure" in r.stderr
    ran = {w for e, _, w, _ in events if e == "end"}
    assert {"report BeamRider -", "train Pong separate"} <= ran
    assert "train Pong cnn" not in {w for _, _, w, _ in events}


def test_one_folder_for_several_games_is_refused_before_any_run(tmp_path):
    r, events = _run(tmp_path, "BeamRider", "Pong", OUT=str(tmp_path / "one"))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"OUT={tmp_path / 'one'} names one game's folder, but 2 games were given: unset OUT "
        "(each game goes to outputs/table3_cpu/<Game>)"
    ]
    assert events == []


def test_no_game_prints_the_usage(tmp_path):
    r, events = _run(tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip() == "usage: results/run_table3_cpu.sh <Game> [<Game> ...]"
    assert events == []
