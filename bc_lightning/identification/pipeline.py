"""The identification pipeline behind ``python -m bc_lightning.identify``.

1. Each of the K players gets the training app's dataset (the data cache is reused) and one clone,
   trained by :func:`bc_lightning.training.train` with that player (clone k with seed ``seed + k``).
2. Each clone's temperature is fitted on its own validation split.
3. Each player plays held-out trajectories (``eval.heldout``; player k from seed ``seed + k``),
   stored like any dataset and checked disjoint from every player's training seeds.
4. Every held-out trajectory is scored under every clone (selected actions, and taken actions
   through the sticky mixture) and under every player's action frequencies (the unigram
   baseline); the highest score names the player.
5. Cross-imitation: Algorithm 1 with player j driving and every clone k predicting (``eval.interpolatory``).

Recorded players (``dataset:<folder>``, e.g. Atari-HEAD's subjects) cannot play here. Each
subject's clone learns from its training trials, and its held-out trajectories are its clone's
validation trials (whole trials), scored under every clone. Without a live player there is no
cross-imitation and no pooled VAE; the temperature is not fitted, since those validation trials
are the held-out ones; and the taken-action methods use no sticky mixture (the data records no
sticky repeats), so they equal the selected-action ones.
"""

from __future__ import annotations

import copy
import json
import logging
import os
import shutil
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from hydra.utils import instantiate

from bc_lightning.config_checks import check_identify, check_train
from bc_lightning.data.datamodule import StackDataset
from bc_lightning.data.datamodule_factory import build_datamodule
from bc_lightning.data.dataset_builder import ensure_dataset, training_seeds
from bc_lightning.data.protocol import Protocol
from bc_lightning.data.store import atomic_write_json
from bc_lightning.evaluation.algorithm1 import Condition, check_seeds, evaluate
from bc_lightning.games import check_game, n_actions
from bc_lightning.identification import identify_outputs
from bc_lightning.identification.calibration import fit_temperature, log_softmax, nll
from bc_lightning.identification.likelihood import (
    FULL,
    clone_logits,
    identification,
    prefix_scores,
    selected_loglik,
    sticky_loglik,
    unigram_logp,
)
from bc_lightning.identification.pooled import PooledDataModule
from bc_lightning.identification.roster import RosterEntry, is_recorded, parse_roster, recorded_play
from bc_lightning.models import load_imitator
from bc_lightning.paper import protocol_deviations
from bc_lightning.players.player_interface import check_player_fits
from bc_lightning.recorded_paths import portable_path, read_results_json
from bc_lightning.training import fit, train

log = logging.getLogger(__name__)

#: Scoring methods: (name, description). ``clone_*`` use the temperature-scaled clones.
METHODS = {
    "clone_selected": "clone, selected actions (temperature-scaled)",
    "clone_taken": "clone, taken actions only (sticky mixture, temperature-scaled)",
    "clone_selected_raw": "clone, selected actions (T = 1)",
    "unigram_selected": "action frequencies, selected actions",
    "unigram_taken": "action frequencies, taken actions (sticky mixture)",
}


def clone_config(cfg: DictConfig, entry: RosterEntry, k: int, out_dir: Path) -> DictConfig:
    """The training app's config for clone ``k``: its player, its own run folder and seed."""
    c = copy.deepcopy(cfg)
    OmegaConf.set_struct(c, False)
    # A training config, as `train` takes it: identification's own settings stay with identify.
    for key in ("identify", "players"):
        c.pop(key, None)
    c.eval.pop("heldout", None)
    if is_recorded(entry):  # its clone learns from the recorded folder: no player to load
        c.player = None
        c.data.source = "dataset"
        c.data.dataset_dir = entry.config["dataset_dir"]
    else:
        c.player = OmegaConf.create(entry.config)
    c.paths.output_dir = str(out_dir / "clones" / entry.name)
    c.seed = int(cfg.seed) + k
    last = out_dir / "clones" / entry.name / "checkpoints" / "last.ckpt"
    c.ckpt_path = str(last) if last.is_file() else None  # a killed clone resumes where it stopped
    return c


def heldout_protocol(cfg: DictConfig, k: int) -> Protocol:
    cond = Condition.from_config(cfg.eval.heldout)
    return replace(cond, seed=cond.seed + k).protocol()


def _train_or_reuse(ccfg: DictConfig, entry: RosterEntry, player) -> dict:
    res_p = Path(ccfg.paths.output_dir) / "results.json"
    if res_p.is_file():
        res = read_results_json(res_p)
        best = (res.get("checkpoints") or {}).get("best")
        if res.get("player", {}).get("identity") == player.identity and res.get("seed") == ccfg.seed and best and Path(best).is_file():
            log.info("reusing the clone of %s from %s", entry.name, res_p.parent)
            return res
    return train(ccfg)


def _val_logits(model, dm) -> tuple[np.ndarray, np.ndarray]:
    """All validation samples' logits float64 (N, A) and selected actions int64 (N,)."""
    ds = dm.val_set
    n = len(ds)
    logits, labels = [], []
    for i in range(0, n, 512):
        obs, act = ds[np.arange(i, min(i + 512, n))]
        logits.append(clone_logits(model, obs))
        labels.append(act.numpy())
    na = int(model.hparams["n_actions"])
    return (np.concatenate(logits) if logits else np.zeros((0, na))), (np.concatenate(labels) if labels else np.zeros(0, np.int64))


def _portable_spec(spec: str) -> str:
    """A roster spec as typed from the working directory: ``file:/abs/x.zip`` -> ``file:x.zip``
    when below it (a committed identify.md names no machine's folders)."""
    kind, sep, arg = spec.partition(":")
    if kind == "file" and sep and os.path.isabs(arg):
        return f"file:{portable_path(arg, Path.cwd())}"
    return spec


def player_card(entry: RosterEntry, player) -> dict:
    """What identifies a player in the results: spec, name, weights' identity, file and its card."""
    card = {"name": entry.name, "spec": _portable_spec(entry.spec), "player_name": player.name, "identity": player.identity,
            "n_actions": int(player.n_actions)}
    path = getattr(player, "path", None)
    if path is not None:
        card["path"] = str(path)
        side = Path(path).with_suffix(".json")
        if side.is_file():
            card["card_file"] = str(side)
    for k in ("algo",):
        if hasattr(player, k):
            card[k] = getattr(player, k)
    return card


@dataclass
class Roster:
    """The players to tell apart, loaded and checked: entries, players, clone configs, their
    training seeds (kept out of every evaluation) and the players' cards."""

    entries: list[RosterEntry]
    players: list
    clone_cfgs: list[DictConfig]
    seeds: set[int]
    cards: list[dict]
    recorded: bool = False


@dataclass
class Clones:
    """One clone per player, its temperature and its training data's action frequencies."""

    models: list
    temperatures: list[float]
    action_freqs: list[np.ndarray]
    #: Per clone, its DataModule's reader and validation trajectories (recorded play's held-out trials).
    validation: list = None  # type: ignore[assignment]


def run_identification(cfg: DictConfig) -> dict:
    """The whole pipeline; writes ``identify.json``, ``identify.md``, figures and TensorBoard in the run folder."""
    t_start = time.time()
    check_identify(cfg)
    game = check_game(cfg.game.name)
    na = n_actions(game)
    out_dir = Path(cfg.paths.output_dir)
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg.torch_threads))
    roster = load_roster(cfg, game, na, out_dir)  # everything the input can get wrong, before any step
    walls: dict[str, float] = {}

    t0 = time.time()
    clones, per_player = train_clones(cfg, roster, game, na)
    walls["data_and_clones_s"] = round(time.time() - t0, 1)
    t0 = time.time()
    held = recorded_heldout(clones, per_player) if roster.recorded else play_heldout(cfg, roster.players, per_player, game)
    walls["heldout_s"] = round(time.time() - t0, 1)
    t0 = time.time()
    lengths = [int(n) for n in cfg.identify.lengths]
    # Recorded play holds no sticky repeats to mix in (its taken action is its selected one).
    sticky = 0.0 if roster.recorded else float(Condition.from_config(cfg.eval.heldout).rules.sticky_p)
    scored = score_heldout(held, clones, lengths, sticky, na)
    for k, own in enumerate(own_likelihood(held, clones)):
        if own is not None:
            per_player[k]["own_likelihood"] = own
    walls["scoring_s"] = round(time.time() - t0, 1)
    t0 = time.time()
    live = not roster.recorded  # cross-imitation and the pooled VAE need players that play
    cross = cross_imitation(cfg, roster, clones, per_player, game, out_dir) if cfg.identify.cross_imitation and live else None
    walls["cross_imitation_s"] = round(time.time() - t0, 1)
    pooled = None
    if cfg.identify.pooled_vae and live:  # the Combined VAE on the pooled data: the latent space coloured by player
        t0 = time.time()
        pooled = train_pooled_vae(cfg, roster.clone_cfgs, roster.players, out_dir)
        walls["pooled_vae_s"] = round(time.time() - t0, 1)
    walls["total_s"] = round(time.time() - t_start, 1)
    result = _result(cfg, game, roster, clones, per_player, lengths, scored, cross, pooled, walls)
    identify_outputs.write_outputs(result, out_dir, [e.name for e in roster.entries], game)
    return result


def load_roster(cfg: DictConfig, game: str, na: int, out_dir: Path) -> Roster:
    """Parse and load the players, check every clone's training config and the evaluation seeds,
    and copy the players' cards into the run folder."""
    entries = parse_roster(OmegaConf.to_container(cfg.players, resolve=True), game, na, str(cfg.paths.cache_dir))
    recorded = is_recorded(entries[0])
    players = []
    for e in entries:
        p = recorded_play(e) if recorded else instantiate(e.config)
        check_player_fits(p, game, na)
        players.append(p)
    ccfgs = [clone_config(cfg, e, k, out_dir) for k, e in enumerate(entries)]
    for c in ccfgs:  # each clone's whole training config, as train checks its own, before any clone trains
        check_train(c)
    if recorded:  # no seeds to keep apart: nothing is played here
        return _finish_roster(entries, players, ccfgs, set(), out_dir, recorded=True)
    seeds: set[int] = set()
    for c, p in zip(ccfgs, players, strict=True):
        seeds |= training_seeds(c, p)
    force = bool(cfg.identify.force)
    held_cond = Condition.from_config(cfg.eval.heldout)
    for k in range(len(entries)):
        check_seeds(replace(held_cond, seed=held_cond.seed + k), seeds, force=force)
    if cfg.identify.cross_imitation:
        check_seeds(Condition.from_config(cfg.eval.interpolatory), seeds, force=force)
    return _finish_roster(entries, players, ccfgs, seeds, out_dir, recorded=False)


def _finish_roster(entries: list[RosterEntry], players: list, ccfgs: list[DictConfig], seeds: set[int], out_dir: Path,
                   *, recorded: bool) -> Roster:
    """The checked roster, with the players' cards copied into the run folder."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cards = [player_card(e, p) for e, p in zip(entries, players, strict=True)]
    (out_dir / "players").mkdir(exist_ok=True)
    for c in cards:
        if "card_file" in c:
            shutil.copyfile(c["card_file"], out_dir / "players" / f"{c['name']}.json")
    return Roster(entries, players, ccfgs, seeds, cards, recorded=recorded)


def train_clones(cfg: DictConfig, roster: Roster, game: str, na: int) -> tuple[Clones, list[dict]]:
    """Stages 1-2: each player's dataset and clone, the clone's temperature and the data's action
    frequencies; and per player the record the results keep."""
    clones = Clones([], [], [], [])
    per_player = []
    for k, (e, p, c) in enumerate(zip(roster.entries, roster.players, roster.clone_cfgs, strict=True)):
        log.info("player %d/%d %s: data and clone", k + 1, len(roster.entries), e.name)
        res = _train_or_reuse(c, e, p)
        # Recorded play's validation trials are its held-out ones, so its clone is the end of
        # training's: the best-validation checkpoint was picked on the very trials it is scored on.
        weights = "last" if roster.recorded else "best"
        model = load_imitator(res["checkpoints"][weights], game=game, n_actions=na)
        dm, info = build_datamodule(c, p)
        logits, labels = _val_logits(model, dm)
        # Recorded play's validation trials are its held-out ones: a temperature fitted there would peek.
        temp = fit_temperature(logits, labels) if cfg.identify.calibrate and not roster.recorded else 1.0
        clones.models.append(model)
        clones.temperatures.append(temp)
        clones.action_freqs.append(dm.train_set.actions)
        clones.validation.append((dm.reader, list(dm.val_idx)))
        per_player.append({
            "dataset": info["dataset_dir"], **dm.counts(),
            "clone_run": c.paths.output_dir, "clone_checkpoint": res["checkpoints"][weights],
            "clone_val_acc": res.get("val_acc_best"), "temperature": temp,
            "val_nll_raw": _nll(logits, labels, 1.0), "val_nll_scaled": _nll(logits, labels, temp),
            "action_freq": (np.bincount(dm.train_set.actions, minlength=na) / max(len(dm.train_set.actions), 1)).tolist(),
            "mean_return_raw": info["summary"]["mean_return_raw"],
            "clone_wall_time_s": res.get("wall_time_s"),
        })
        log.info("%s: clone val acc %s, T = %.3g", e.name, res.get("val_acc_best"), temp)
    return clones, per_player


def recorded_heldout(clones: Clones, per_player: list[dict]) -> list[tuple]:
    """Stage 3 for recorded play: each subject's held-out trials are its clone's validation split."""
    for k, (reader, idx) in enumerate(clones.validation):
        steps = int(sum(reader.records[i]["length"] for i in idx))
        per_player[k].update(heldout_dataset=str(reader.root), heldout_trajectories=len(idx), heldout_steps=steps,
                             heldout_mean_length=steps / max(len(idx), 1),
                             heldout_trials=sorted({str(reader.records[i].get("group", i)) for i in idx}))
    return list(clones.validation)


def play_heldout(cfg: DictConfig, players: list, per_player: list[dict], game: str) -> list[tuple]:
    """Stage 3: each player's held-out trajectories (player k from seed ``eval.heldout.seed + k``),
    as ``(reader, trajectory indices)``."""
    held = []
    for k, p in enumerate(players):
        reader, info = ensure_dataset(game, p, heldout_protocol(cfg, k), cfg.data.cache_root,
                                      n_envs=int(cfg.identify.n_envs), workers=int(cfg.identify.workers),
                                      env_backend=cfg.identify.env_backend, verify=cfg.data.verify)
        held.append((reader, list(range(len(reader)))))
        per_player[k]["heldout_dataset"] = info["dataset_dir"]
        per_player[k]["heldout_trajectories"] = len(reader)
        per_player[k]["heldout_steps"] = info["summary"]["steps"]
        per_player[k]["heldout_mean_length"] = info["summary"]["steps"] / max(len(reader), 1)
    return held


def score_heldout(held: list, clones: Clones, lengths: list[int], sticky: float, na: int) -> dict:
    """Stages 4-5: every held-out trajectory scored under every clone and action-frequency
    baseline; the identification accuracy per method and prefix length, and the full-length
    confusion. Returns ``accuracy``, ``confusion``, ``truth`` (the true player per trajectory)
    and ``lengths`` (each trajectory's)."""
    scores = {m: {n: [] for n in [*lengths, FULL]} for m in METHODS}
    truth, traj_len = [], []
    uni = [unigram_logp(f, na, 1)[0] for f in clones.action_freqs]
    for j, (reader, indices) in enumerate(held):
        for i in indices:
            row = _trajectory_scores(reader, i, clones, uni, lengths, sticky, na)
            for m in METHODS:
                for n in [*lengths, FULL]:
                    scores[m][n].append([r[n] for r in row[m]])
            truth.append(j)
            traj_len.append(int(reader.records[i]["length"]))
    truth_a = np.asarray(truth)
    accuracy, confusion = {}, {}
    for m in METHODS:
        accuracy[m] = {}
        for n in [*lengths, FULL]:
            acc, conf = identification(np.asarray(scores[m][n]), truth_a)
            accuracy[m][str(n)] = acc
            if n == FULL:
                confusion[m] = conf.tolist()
    return {"accuracy": accuracy, "confusion": confusion, "truth": truth, "lengths": traj_len}


def own_likelihood(held: list, clones: Clones) -> list[dict | None]:
    """Per player whose held-out data carries π (a player that samples): how close its own clone's
    log-likelihood of the selected actions comes to the player's own, in nats per step over all
    its held-out steps. ``None`` for a greedy player (its own log-likelihood is 0: it drew from a one-hot)."""
    out: list[dict | None] = []
    for j, (reader, indices) in enumerate(held):
        if not reader.samples_actions:
            out.append(None)
            continue
        own = clone = 0.0
        steps = 0
        for i in indices:
            L = int(reader.records[i]["length"])
            if not L:
                continue
            obs, sel = StackDataset(reader, [i])[np.arange(L)]
            sel = sel.numpy()
            pi = reader.action_distribution(i).astype(np.float64)
            # float16 on disk: a drawn action's mass is never 0, but may round below float16's range.
            own += float(np.log(np.maximum(pi[np.arange(L), sel], 1e-12)).sum())
            lp = log_softmax(clone_logits(clones.models[j], obs) / clones.temperatures[j])
            clone += float(lp[np.arange(L), sel].sum())
            steps += L
        out.append({"player_nats_per_step": own / max(steps, 1), "clone_nats_per_step": clone / max(steps, 1),
                    "gap_nats_per_step": (own - clone) / max(steps, 1), "steps": steps})
    return out


def _trajectory_scores(reader, i: int, clones: Clones, uni: list[np.ndarray], lengths: list[int], sticky: float,
                       na: int) -> dict[str, list[dict]]:
    """One held-out trajectory's prefix scores, per method, under each clone k (list index k)."""
    rec = reader.records[i]
    L = int(rec["length"])
    obs, sel = StackDataset(reader, [i])[np.arange(L)]
    sel = sel.numpy()
    taken = reader.trajectory(i).labels["taken"].astype(np.int64)
    prev_known = int(rec["random_actions"]) > 0
    row: dict[str, list[dict]] = {m: [] for m in METHODS}
    for k, model in enumerate(clones.models):
        logits = clone_logits(model, obs)
        lp_raw = log_softmax(logits)
        lp = log_softmax(logits / clones.temperatures[k])
        u = np.broadcast_to(uni[k], (L, na))
        step = {
            "clone_selected": selected_loglik(lp, sel),
            "clone_taken": sticky_loglik(lp, taken, sticky, previous_known=prev_known),
            "clone_selected_raw": selected_loglik(lp_raw, sel),
            "unigram_selected": selected_loglik(u, sel),
            "unigram_taken": sticky_loglik(u, taken, sticky, previous_known=prev_known),
        }
        for m, s in step.items():
            row[m].append(prefix_scores(s, lengths))
    return row


def cross_imitation(cfg: DictConfig, roster: Roster, clones: Clones, per_player: list[dict], game: str,
                    out_dir: Path) -> list[list[float]]:
    """Clone k's Algorithm-1 accuracy when player j drives (``eval.interpolatory``): the matrix
    [j][k]. Each driver's row is kept in ``cross/<name>.json`` and reused by a rerun."""
    named = {e.name: m for e, m in zip(roster.entries, clones.models, strict=True)}
    condition = OmegaConf.to_container(cfg.eval.interpolatory)
    cross = []
    for j, (e, p) in enumerate(zip(roster.entries, roster.players, strict=True)):
        cache = out_dir / "cross" / f"{e.name}.json"
        got = json.loads(cache.read_text()) if cache.is_file() else None
        if not got or list(got.get("clones", {})) != list(named) or got.get("condition") != condition:
            res = evaluate(p, named, game, Condition.from_config(cfg.eval.interpolatory),
                           n_envs=int(cfg.identify.n_envs), workers=int(cfg.identify.workers),
                           env_backend=cfg.identify.env_backend, training_seeds=roster.seeds, force=bool(cfg.identify.force))
            got = {"driver": e.name, "condition": condition,
                   "clones": {n: {"mean": r["mean"], "se2": r["se2"], "steps": r["steps"],
                                  "player_score_mean": r["player_score_mean"]} for n, r in res.items()}}
            cache.parent.mkdir(exist_ok=True)
            atomic_write_json(cache, got)
        cross.append([got["clones"][n]["mean"] for n in named])
        per_player[j]["cross_player_score_mean"] = next(iter(got["clones"].values()))["player_score_mean"]
    return cross


def _result(cfg: DictConfig, game: str, roster: Roster, clones: Clones, per_player: list[dict], lengths: list[int],
            scored: dict, cross, pooled, walls: dict) -> dict:
    """identify.json's content."""
    k_players = len(roster.entries)
    return {
        "game": game,
        "K": k_players,
        "players": [{**c, **pp} for c, pp in zip(roster.cards, per_player, strict=True)],
        "model": str(clones.models[0].hparams.get("model_name")),
        "lengths": [*lengths, FULL],
        "methods": METHODS,
        "accuracy": scored["accuracy"],
        "chance": 1.0 / k_players,
        "confusion_full": scored["confusion"],
        "heldout": {"trajectories": len(scored["truth"]),
                    "mean_length": float(np.mean(scored["lengths"])) if scored["lengths"] else 0.0,
                    "condition": OmegaConf.to_container(cfg.eval.heldout)},
        "cross_imitation": {"matrix": cross, "rows": "driver (player j)", "cols": "clone k",
                            "condition": OmegaConf.to_container(cfg.eval.interpolatory)} if cross is not None else None,
        "pooled_vae": pooled,
        "label": _recorded_label(roster) if roster.recorded else _label(cfg),
        "seed": int(cfg.seed),
        "wall_times": walls,
    }


def _label(cfg: DictConfig) -> str | None:
    """The clones' and the cross-imitation's departures from the paper's protocol (the held-out
    identification trajectories have no counterpart in the paper)."""
    lc = copy.deepcopy(cfg)
    OmegaConf.set_struct(lc, False)
    lc.eval = {"interpolatory": cfg.eval.interpolatory} if cfg.identify.cross_imitation else {}
    out = [d.replace("interpolatory ", "cross-imitation ", 1) if d.startswith("interpolatory ") else d
           for d in protocol_deviations(lc)]
    return "; ".join(out) or None


def _recorded_label(roster: Roster) -> str:
    """How identification of recorded players departs from the live pipeline (and the paper)."""
    return ("recorded play: each subject's held-out trajectories are its clone's validation trials (whole trials), "
            "scored under the clones' final weights (not the best-validation ones, picked on those trials), "
            "no cross-imitation or pooled VAE (no live player), no temperature fit (T = 1), no sticky mixture "
            "(the taken-action methods equal the selected-action ones)")


def _nll(logits: np.ndarray, labels: np.ndarray, t: float) -> float | None:
    return nll(logits, labels, t) if len(labels) else None


def train_pooled_vae(cfg: DictConfig, ccfgs: list[DictConfig], players: list, out_dir: Path) -> dict:
    """Fit the Combined VAE (``identify.pooled_model``) on all players' training splits pooled."""
    import lightning as L


    run = out_dir / "pooled_vae"
    best = run / "pooled.json"
    if best.is_file():
        got = json.loads(best.read_text())
        if Path(got["checkpoint"]).is_file():
            log.info("reusing the pooled Combined VAE %s", got["checkpoint"])
            return got
    modules = [build_datamodule(c, p)[0] for c, p in zip(ccfgs, players, strict=True)]
    d = cfg.data
    dm = PooledDataModule(modules, batch_size=int(d.batch_size), num_workers=int(d.num_workers),
                          pin_memory=bool(d.pin_memory), shuffle_seed=int(d.shuffle_seed))
    pc = copy.deepcopy(cfg)
    OmegaConf.set_struct(pc, False)
    pc.model = cfg.identify.pooled_model
    if cfg.identify.get("pooled_epochs"):
        pc.epochs = int(cfg.identify.pooled_epochs)
    pc.paths.output_dir = str(run)
    last = run / "checkpoints" / "last.ckpt"
    pc.ckpt_path = str(last) if last.is_file() else None
    L.seed_everything(int(cfg.seed), workers=True)
    trainer, model, callbacks = fit(pc, dm, run)
    ckpt = next((c for c in callbacks if isinstance(c, L.pytorch.callbacks.ModelCheckpoint) and not c.monitor), None)
    path = str(ckpt.best_model_path) if ckpt is not None and ckpt.best_model_path else str(run / "pooled.ckpt")
    if not Path(path).is_file():
        trainer.save_checkpoint(path)
    got = {"checkpoint": path, "model": str(model.hparams.get("model_name")), **dm.counts(),
           "val_acc": float(trainer.callback_metrics["val/acc"]) if "val/acc" in trainer.callback_metrics else None}
    atomic_write_json(best, got)
    return got
