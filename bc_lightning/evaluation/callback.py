"""Algorithm 1 as a Lightning callback: both conditions at the end of fit, optionally a cheap
version every N epochs; results go to TensorBoard, a CSV and the run's results.json."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import lightning as L

from bc_lightning.evaluation.algorithm1 import (
    Condition,
    confusion_figure,
    evaluate,
    summary_row,
    write_per_episode_csv,
)
from bc_lightning.field_checks import FieldValueError, require_int
from bc_lightning.games import action_labels
from bc_lightning.players.player_interface import Player
from bc_lightning.vector_env import BACKENDS

log = logging.getLogger(__name__)


#: results.json keys of a condition -> their TensorBoard tags under eval/<condition>/.
CEILING_SCALARS = {"ceiling_mean": "ceiling", "expected_agreement_mean": "expected_agreement",
                   "accuracy_over_ceiling": "acc_over_ceiling", "cross_entropy_mean": "cross_entropy_nats",
                   "kl_mean": "kl_nats"}


def log_condition(trainer: L.Trainer, prefix: str, res: dict, labels: list[str], step: int) -> None:
    """Scalars ``{prefix}/acc`` etc. and the confusion matrix image, on every logger that takes them."""
    scalars = {f"{prefix}/acc": res["mean"], f"{prefix}/acc_se2": res["se2"],
               f"{prefix}/acc_nonrepeated": res["nonrepeated_mean"],
               f"{prefix}/player_score": res["player_score_mean"], f"{prefix}/steps": float(res["steps"])}
    # Against the player's own distribution (1 for a greedy player's ceiling), where computed.
    for key, tag in CEILING_SCALARS.items():
        if key in res:
            scalars[f"{prefix}/{tag}"] = res[key]
    log_scalars_and_confusion(trainer, prefix, scalars, res["confusion"], labels, step)


def log_scalars_and_confusion(trainer: L.Trainer, prefix: str, scalars: dict, confusion, labels: list[str],
                              step: int) -> None:
    """``scalars`` and the confusion matrix image ``{prefix}/confusion`` on every logger that takes them."""
    for lg in trainer.loggers:
        lg.log_metrics(scalars, step=step)
        exp = getattr(lg, "experiment", None)
        if hasattr(exp, "add_figure"):
            exp.add_figure(f"{prefix}/confusion", confusion_figure(confusion, labels, prefix), global_step=step)


class Algorithm1Callback(L.Callback):
    """Evaluate the module being trained by playing (Algorithm 1).

    It scores the weights the module holds when fit ends (the last epoch's, not the best
    checkpoint's), and says so: every condition's result carries ``"weights": "final"`` (periodic
    runs: ``"current"``, the weights of the epoch that just ended).

    Args:
        player: the player that drives the game (the one the data came from).
        game: the game's name.
        conditions: name -> condition config (``interpolatory``, ``extrapolatory``).
        n_envs: environments in lockstep.
        workers: emulator worker processes (0: all in this process), or C++ threads on ``ale_vector``.
        env_backend: ``python`` or ``ale_vector`` (:func:`~bc_lightning.vector_env.make_vec_env`).
        every_n_epochs: also run a cheap version every N epochs (0: never), with
            ``periodic_episodes`` episodes per condition, logged under ``eval_periodic/``.
        output_dir: where the per-episode CSV and confusion PNGs go (default: the trainer's root).
        force: evaluate even if episode seeds overlap training seeds (warns loudly).
        driver: ``player`` (Algorithm 1) or ``imitator`` (the clone plays; adds ``clone_score``).
        full_games: with ``driver=imitator``, full games for the clone's and the player's score.
    """

    @staticmethod
    def check_kwargs(**kw) -> None:
        """The ranges of the callback's own settings (the config schema calls it first)."""
        require_int("n_envs", kw.get("n_envs", 1), 1, hint=" (environments in lockstep)")
        require_int("workers", kw.get("workers", 0), 0, hint=" (0 steps the emulators in this process)")
        if kw.get("env_backend", "python") not in BACKENDS:
            raise FieldValueError("env_backend", kw["env_backend"], " or ".join(BACKENDS))
        require_int("every_n_epochs", kw.get("every_n_epochs", 0), 0)
        require_int("periodic_episodes", kw.get("periodic_episodes", 1), 1)

    def __init__(self, player: Player, game: str, conditions: dict, n_envs: int = 16, workers: int = 0,
                 env_backend: str = "python", every_n_epochs: int = 0,
                 periodic_episodes: int = 30, output_dir: str | None = None, force: bool = False,
                 driver: str = "player", full_games: int = 10) -> None:
        self.player = player
        self.game = game
        self.conditions = [Condition.from_config(c) for c in conditions.values()]
        self.n_envs = n_envs
        self.workers = workers
        self.env_backend = env_backend
        self.every_n_epochs = every_n_epochs
        self.periodic_episodes = periodic_episodes
        self.output_dir = output_dir
        self.force = force
        self.driver = driver
        self.full_games = full_games
        self.results: dict = {}
        self._labels: list[str] | None = None

    def _run(self, trainer: L.Trainer, pl_module: L.LightningModule, conds: list[Condition], prefix: str) -> dict:
        name = str(pl_module.hparams.get("model_name", "imitator"))
        dm = trainer.datamodule
        seeds = [r["seed"] for r in dm.reader.records] if dm is not None and hasattr(dm, "reader") else []
        self._labels = self._labels or action_labels(self.game)
        out = {}
        for cond in conds:
            res = evaluate(self.player, {name: pl_module}, self.game, cond, n_envs=self.n_envs,
                           workers=self.workers, env_backend=self.env_backend, training_seeds=seeds, force=self.force,
                           driver=self.driver if prefix == "eval" else "player", full_games=self.full_games)[name]
            # Periodic runs score the weights of the epoch that just ended, the last run the final ones.
            weights = "final" if prefix == "eval" else "current"
            res = {**res, "weights": weights, "epoch": int(trainer.current_epoch), "global_step": int(trainer.global_step)}
            log_condition(trainer, f"{prefix}/{cond.name}", res, self._labels, trainer.global_step)
            log.info("%s %s, %s weights (epoch %d): %.2f%% +- %.2f (%d episodes, %d steps, %.0f s)", prefix,
                     cond.name, weights, trainer.current_epoch, 100 * res["mean"], 100 * res["se2"], res["episodes"],
                     res["steps"], res["wall_time_s"])
            out[cond.name] = res
        return out

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        n = self.every_n_epochs
        if not n or not trainer.is_global_zero or (trainer.current_epoch + 1) % n or trainer.sanity_checking:
            return
        conds = [replace(c, episodes=min(c.episodes, self.periodic_episodes)) for c in self.conditions]
        self._run(trainer, pl_module, conds, "eval_periodic")

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.is_global_zero:
            return
        res = self._run(trainer, pl_module, self.conditions, "eval")
        out = Path(self.output_dir or trainer.default_root_dir)
        name = str(pl_module.hparams.get("model_name", "imitator"))
        write_per_episode_csv(out / "eval_per_episode.csv", {name: res})
        for cname, r in res.items():
            fig = confusion_figure(r["confusion"], self._labels or [], f"{name} {cname}")
            fig.savefig(out / f"confusion_{cname}.png")
        # The confusion matrix's rows (player) and columns (imitator) follow these action names.
        self.results = {cname: {**summary_row(r), "actions": self._labels} for cname, r in res.items()}
        self.results["eval_per_episode_csv"] = str(out / "eval_per_episode.csv")


class OfflineAgreementCallback(L.Callback):
    """Score the module being trained on the held-out episodes of recorded play, at the end of fit.

    Used in place of :class:`Algorithm1Callback` when the data was recorded elsewhere
    (``data.source=dataset|minari``), which has no live player to play new episodes with
    (:mod:`bc_lightning.evaluation.offline_agreement`). The held-out episodes are the
    DataModule's validation split. Results go to TensorBoard (``eval/offline/...``, the
    confusion matrix), ``offline_per_episode.csv``, a confusion PNG and the run's results.json
    (``offline_agreement``), with the weights the module holds when fit ends (``"final"``).
    """

    def __init__(self, game: str, output_dir: str | None = None) -> None:
        self.game = game
        self.output_dir = output_dir
        self.results: dict = {}

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.is_global_zero:
            return
        from bc_lightning.evaluation.offline_agreement import offline_agreement, write_offline_csv

        dm = trainer.datamodule
        name = str(pl_module.hparams.get("model_name", "imitator"))
        res = offline_agreement(pl_module, dm.reader, dm.val_idx, dm.train_idx, name=name)
        res = {**res, "weights": "final", "epoch": int(trainer.current_epoch), "global_step": int(trainer.global_step)}
        labels = action_labels(self.game)
        step = trainer.global_step
        scalars = {"eval/offline/acc": res["mean"], "eval/offline/acc_se2": res["se2"],
                   "eval/offline/acc_nonrepeated": res["nonrepeated_mean"],
                   "eval/offline/majority_share": res["majority_baseline"]["mean"]}
        for key, tag in CEILING_SCALARS.items():  # the cross-entropy always; the ceiling where π is recorded
            if key in res:
                scalars[f"eval/offline/{tag}"] = res[key]
        log_scalars_and_confusion(trainer, "eval/offline", scalars, res["confusion"], labels, step)
        out = Path(self.output_dir or trainer.default_root_dir)
        write_offline_csv(out / "offline_per_episode.csv", name, res)
        confusion_figure(res["confusion"], labels, f"{name} offline agreement").savefig(out / "confusion_offline.png")
        log.info("%s: %.2f%% +- %.2f on %d held-out episodes (%d steps); majority baseline %.2f%%", res["label"],
                 100 * res["mean"], 100 * res["se2"], res["episodes"], res["steps"],
                 100 * res["majority_baseline"]["mean"])
        self.results = {"offline_agreement": {**summary_row(res), "actions": labels,
                                              "per_episode_csv": str(out / "offline_per_episode.csv")}}
