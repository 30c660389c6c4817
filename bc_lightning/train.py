"""``python -m bc_lightning.train game=Breakout model=combined``: data, training, results.json.

The flow: compose the config, then :func:`bc_lightning.training.train` (get or generate the
dataset, fit with the Lightning Trainer, write ``results.json`` in the run folder), which returns
the results; the Hydra entry point returns ``cfg.optimized_metric`` so that sweepers can optimize
it, and runs a multirun's points through :func:`train_point`.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig

from bc_lightning import conf_dir
from bc_lightning.cli_errors import cli_errors, run_cli
from bc_lightning.config_checks import check_train
from bc_lightning.model_names import model_name_of
from bc_lightning.console import quiet_console, remove_empty_run_folder
# The library's training run; re-exported, so that ``from bc_lightning.train import train`` works.
from bc_lightning.training import ResumeError, fit, format_summary, resume_command, train  # noqa: F401

log = logging.getLogger(__name__)


def train_point(cfg: DictConfig) -> dict:
    """One point of a multirun: :func:`train`, except that the point's folder is claimed for its
    overrides, a point that already finished (or failed) is not run again, a killed one resumes
    from its ``last.ckpt``, and a failure of its own (divergence) is recorded in its results.json
    with ``status: failed`` instead of stopping the sweep."""
    from bc_lightning.sweep import claim_point, failed_point, finished_point, point_failure, point_overrides

    check_train(cfg)  # a bad config stops the whole sweep, before any folder is claimed
    out_dir = Path(cfg.paths.output_dir)
    claim_point(out_dir, point_overrides())
    done = finished_point(out_dir)
    if done is not None:
        log.info("sweep point already %s in %s: skipped", "finished" if done.get("status", "ok") == "ok"
                 else "failed", out_dir)
        return done
    if cfg.get("ckpt_path") is None and (out_dir / "checkpoints" / "last.ckpt").is_file():
        log.info("resuming the sweep point from %s", out_dir / "checkpoints" / "last.ckpt")
        cfg.ckpt_path = "last"
    t0 = time.time()
    try:
        return train(cfg)
    except Exception as e:
        reason = point_failure(e)
        if reason is None:
            raise
        return failed_point(out_dir, str(cfg.game.name), model_name_of(cfg) or "?", reason, time.time() - t0)


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="train")
def main(cfg: DictConfig) -> float | None:
    quiet_console()
    from bc_lightning.callbacks import TrainingInterrupted
    from bc_lightning.sweep import in_multirun

    try:
        with cli_errors(cfg):
            try:
                results = train_point(cfg) if in_multirun() else train(cfg)
            except TrainingInterrupted as e:  # not an error: it saved a checkpoint and said how to resume
                sys.exit(128 + e.signum)  # the shell's convention: 130 for Ctrl-C, 143 for SIGTERM
    except BaseException:  # an error, or Ctrl-C before training began
        remove_empty_run_folder(cfg.paths.output_dir)  # a failed start leaves no folder that looks like a run
        raise
    print(format_summary(results, Path(cfg.paths.output_dir)))
    if results.get("status") == "failed":
        return float("nan")  # Optuna marks a NaN trial FAILED and goes on
    value = results.get("metrics", {}).get(cfg.get("optimized_metric") or "", None)
    return value


if __name__ == "__main__":
    run_cli(main, "train")
