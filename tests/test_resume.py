"""Interrupting and resuming training: Ctrl-C saves, timed checkpoints, exact mid-epoch resume."""

from __future__ import annotations

import json
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from .test_train import DATA, _cfg, cache  # noqa: F401  (cache is a fixture)

REPO = Path(__file__).resolve().parents[1]
BATCHES, EPOCHS = 20, 2


def _cmd(run: Path, cache: Path) -> list[str]:
    return [sys.executable, "-m", "bc_lightning.train", "experiment=quick", "model=combined",
            f"hydra.run.dir={run}", f"paths.cache_dir={cache.parent}", *DATA, "callbacks.progress_bar=null",
            "torch_threads=1", f"epochs={EPOCHS}", f"trainer.limit_train_batches={BATCHES}",
            "eval.interpolatory.episodes=2", "eval.extrapolatory.episodes=2", "callbacks.algorithm1.workers=0",
            "checkpoint_every_min=0.03"]   # a timed checkpoint every 1.8 s


@pytest.mark.slow
def test_sigint_mid_epoch_then_readme_resume_matches_an_uninterrupted_run(tmp_path, cache):  # noqa: F811
    """Combined VAE (it samples z, so RNG state matters): killed by Ctrl-C mid-epoch after a timed
    checkpoint, resumed with the command it prints, it ends with the same weights and metrics."""
    ref, run = tmp_path / "uninterrupted", tmp_path / "interrupted"
    ref_proc = subprocess.Popen(_cmd(ref, cache), cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # Hydra logs to stdout, Python's warnings go to stderr: read them together.
    proc = subprocess.Popen(_cmd(run, cache), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    last = run / "checkpoints" / "last.ckpt"
    deadline = time.time() + 900
    while time.time() < deadline and not last.exists() and proc.poll() is None:
        time.sleep(0.05)
    assert last.exists(), "a timed checkpoint was written within the first epoch"
    proc.send_signal(signal.SIGINT)
    err, _ = proc.communicate(timeout=600)
    assert proc.returncode == 130, err[-2000:]
    timed = [int(s) for s in re.findall(r"saved \S+last\.ckpt \(epoch 0, step (\d+)\)", err)]
    ckpt = torch.load(last, map_location="cpu", weights_only=True)
    step = ckpt["global_step"]
    assert timed and timed[0] <= step, "SIGINT came after at least one time-based checkpoint"
    assert 0 < step % BATCHES and step < BATCHES, f"the interrupt checkpoint is mid-epoch 0, got step {step}"
    assert not (run / "results.json").exists()

    # The resume command the run printed: the README's `ckpt_path=last hydra.run.dir=<run folder>`.
    line = next(ln for ln in err.splitlines() if "ckpt_path=last" in ln)
    argv = shlex.split(line.strip())
    assert argv[:3] == ["python", "-m", "bc_lightning.train"] and f"hydra.run.dir={run}" in argv
    resumed = subprocess.run([sys.executable, *argv[1:]], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, timeout=1200)
    assert resumed.returncode == 0, resumed.stdout[-2000:]
    assert f"resuming epoch 0 at batch {step}" in resumed.stdout
    # The command says where its output goes at the start, and how to open it at the end.
    assert f"run folder: {run}" in resumed.stdout and "dataset: " in resumed.stdout
    assert f"tensorboard --logdir {run / 'tensorboard'}" in resumed.stdout
    assert "algorithm1_interpolatory" in resumed.stdout and '"status"' not in resumed.stdout
    ref_proc.communicate(timeout=1200)
    assert ref_proc.returncode == 0

    a, b = (json.loads((d / "results.json").read_text()) for d in (ref, run))
    assert b["global_steps"] == a["global_steps"] == EPOCHS * BATCHES
    assert b["epochs_trained"] == EPOCHS and b["segments"] == 2 and a["segments"] == 1
    for key in ("val_acc_final", "val_loss_recon_final", "metrics"):
        assert b[key] == a[key], key
    for c in ("interpolatory", "extrapolatory"):
        assert b[c]["mean"] == a[c]["mean"] and b[c]["confusion"] == a[c]["confusion"], c
    wa, wb = (torch.load(d / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)["state_dict"]
              for d in (ref, run))
    assert all(torch.equal(wa[k], wb[k]) for k in wa), "bit-identical weights"


def test_ckpt_path_last_without_a_checkpoint_fails_before_any_work(tmp_path, cache):  # noqa: F811
    from bc_lightning.train import ResumeError, train

    cfg = _cfg(tmp_path, cache, "model=cnn", "ckpt_path=last", "data.protocol.trajectories=999")
    with pytest.raises(ResumeError, match=r"no checkpoint to resume at .*last\.ckpt.*hydra\.run\.dir="):
        train(cfg)
    assert not (tmp_path / "results.json").exists()


@pytest.mark.slow
def test_readme_resume_of_a_folder_without_checkpoint_says_so_and_leaves_nothing(tmp_path):
    run = tmp_path / "no_such_run"
    p = subprocess.run([sys.executable, "-m", "bc_lightning.train", "experiment=quick", "ckpt_path=last",
                        f"hydra.run.dir={run}"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert p.returncode != 0
    assert f"no checkpoint to resume at {run / 'checkpoints' / 'last.ckpt'}" in p.stdout + p.stderr
    assert not run.exists(), "a failed start leaves no run folder behind"
