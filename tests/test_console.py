"""Console output: progress lines, one copy of each Lightning message, no noise, no empty run folders."""

from __future__ import annotations

import logging
import sys
import warnings

import pytest


def test_progress_logs_count_rate_and_eta_a_tenth_at_a_time_without_a_terminal(caplog, monkeypatch):
    from bc_lightning.progress import progress

    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    with caplog.at_level(logging.INFO, logger="bc_lightning.progress"):
        with progress(50, "generating Breakout", "trajectories") as bar:
            for _ in range(50):
                bar.advance(1, steps=100)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 10
    assert lines[0].startswith("generating Breakout: 5/50 trajectories, ") and "steps/s" in lines[0]
    assert "ETA" in lines[0] and "elapsed" in lines[0]
    assert lines[-1].startswith("generating Breakout: 50/50 trajectories") and "ETA" not in lines[-1]


def test_quiet_console_prints_lightning_lines_once_and_drops_the_noise(capsys):
    from bc_lightning.console import quiet_console

    root = logging.getLogger()
    handler = logging.StreamHandler(sys.stdout)  # stands in for Hydra's console handler
    root.addHandler(handler)
    old_level = root.level
    root.setLevel(logging.INFO)
    try:
        quiet_console()
        log = logging.getLogger("lightning.pytorch.utilities.rank_zero")
        log.info("GPU available: False, used: False")
        log.info("TPU available: False, using: 0 TPU cores")
        log.info("💡 Tip: For seamless cloud logging, try installing [litlogger](https://pypi.org/project/litlogger/)")
        with warnings.catch_warnings(record=True) as caught:
            warnings.warn("`isinstance(treespec, LeafSpec)` is deprecated, use ...", DeprecationWarning, stacklevel=1)
            warnings.warn("a warning that matters", UserWarning, stacklevel=1)
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)
    out = capsys.readouterr()
    assert (out.out + out.err).count("GPU available") == 1
    assert "TPU" not in out.out + out.err and "litlogger" not in out.out + out.err
    assert [str(w.message) for w in caught] == ["a warning that matters"]


def test_a_failed_start_leaves_no_empty_run_folder(tmp_path):
    from bc_lightning.console import remove_empty_run_folder

    empty, used = tmp_path / "empty", tmp_path / "used"
    for d in (empty, used):
        (d / ".hydra").mkdir(parents=True)
        (d / "train.log").write_text("error")
    (used / "checkpoints").mkdir()
    assert remove_empty_run_folder(empty) and not empty.exists()
    assert not remove_empty_run_folder(used) and (used / "checkpoints").is_dir()


@pytest.mark.parametrize(("command", "config"), [("train", "train"), ("evaluate", "evaluate"), ("generate", "generate"),
                                               ("synthesize", "synthesize"), ("player", "train_player")])
def test_help_starts_with_the_commands_own_usage(command, config):
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        header = compose(config, return_hydra_config=True).hydra.help.header
    assert header.startswith(f"Usage: python -m bc_lightning.{command}") and "Examples:" in header


@pytest.mark.slow
def test_train_help_prints_the_usage_before_hydras_lists():
    import subprocess

    p = subprocess.run([sys.executable, "-m", "bc_lightning.train", "--help"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0
    assert p.stdout.startswith("Usage: python -m bc_lightning.train"), p.stdout[:200]
    assert p.stdout.index("ckpt_path=last") < p.stdout.index("== Configuration groups ==")


def _glibc() -> bool:
    import platform

    return sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"


@pytest.mark.skipif(not _glibc(), reason="the allocator thresholds are glibc's (mallopt)")
def test_glibc_accepts_the_allocator_thresholds_and_the_user_can_opt_out(monkeypatch):
    from bc_lightning.malloc_tuning import OPT_OUT_VAR, tune_malloc

    monkeypatch.delenv("GLIBC_TUNABLES", raising=False)
    monkeypatch.delenv(OPT_OUT_VAR, raising=False)
    assert tune_malloc()  # mallopt refuses (returns 0) a threshold above its maximum
    monkeypatch.setenv(OPT_OUT_VAR, "system")
    assert not tune_malloc()
    monkeypatch.delenv(OPT_OUT_VAR)
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.mmap_threshold=1048576")  # the user's own choice wins
    assert not tune_malloc()


def test_every_command_tunes_the_allocator_before_it_runs(monkeypatch):
    from bc_lightning import malloc_tuning
    from bc_lightning.cli_errors import run_cli

    calls = []
    monkeypatch.setattr(malloc_tuning, "tune_malloc", lambda: calls.append("tuned") or True)
    run_cli(lambda: calls.append("main"))
    assert calls == ["tuned", "main"]
    # Every command's __main__ goes through run_cli.
    from pathlib import Path

    import bc_lightning

    pkg = Path(bc_lightning.__file__).parent
    for name in ("train", "evaluate", "generate", "synthesize", "player", "identify", "report"):
        assert "run_cli(main" in (pkg / f"{name}.py").read_text(), name
    # ... and every Hydra command quiets Lightning's console first (identify trains many clones).
    import ast

    for name in ("train", "evaluate", "generate", "synthesize", "player", "identify"):
        tree = ast.parse((pkg / f"{name}.py").read_text())
        main_fn = next(f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == "main")
        first = main_fn.body[0]
        assert isinstance(first, ast.Expr) and ast.unparse(first) == "quiet_console()", name


def test_log_lines_during_a_live_bar_are_printed_whole_and_no_bar_stays(monkeypatch):
    """A log record while a bar is live goes through the bar's console (whole, above the bar),
    and a finished or interrupted bar leaves one summary line, not a stale bar."""
    import io
    import logging
    import sys

    from rich.console import Console

    from bc_lightning import progress as progress_mod

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    term, screen = Tty(), io.StringIO()
    monkeypatch.setattr(sys, "stderr", term)
    monkeypatch.setattr(progress_mod, "_live_console",
                        lambda: Console(file=screen, force_terminal=True, width=200, color_system=None))
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    root = logging.getLogger()
    monkeypatch.setattr(root, "handlers", [handler])
    monkeypatch.setattr(root, "level", root.level)  # restored afterwards; setLevel also clears the loggers' caches
    root.setLevel(logging.INFO)
    line = "interpolatory: Algorithm-1 accuracy 91.2% +- 0.7 over 300 episodes (a long result line)"
    try:
        with progress_mod.progress(4, "evaluating", "episodes") as p:
            p.advance(1)
            logging.getLogger("bc_lightning.test").info(line)
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    assert line in screen.getvalue(), "printed whole by the live console"
    assert line not in term.getvalue(), "not written under the bar's redraw"
    assert handler.stream is term, "the handler has its terminal back"
    assert "evaluating: 1/4 episodes" in term.getvalue(), "one summary line where the bar was"


def test_the_epoch_bar_counts_from_one_and_gives_the_training_eta(monkeypatch):
    from types import SimpleNamespace

    from bc_lightning import callbacks

    bar = callbacks.RunProgressBar()
    bar._trainer = SimpleNamespace(max_epochs=1)
    assert bar._get_train_description(0).strip() == "Epoch 1/1", "a one-epoch run is not Epoch 0/0"
    bar._trainer = SimpleNamespace(max_epochs=20)
    clock = iter([100.0, 160.0, 160.0])  # epoch 0 started at 100 s, epoch 1 at 160 s, asked at 160 s
    monkeypatch.setattr(callbacks.time, "monotonic", lambda: next(clock))
    bar._epoch_started = {0: next(clock), 1: next(clock)}
    assert bar._get_train_description(1).strip() == "Epoch 2/20 (training ETA 19:00)"
