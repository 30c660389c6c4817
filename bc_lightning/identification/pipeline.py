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
"""

from __future__ import annotations

import copy
import json
import logging
import os
import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from bc_lightning.config_checks import check_identify, check_train
from bc_lightning.data.protocol import Protocol
from bc_lightning.identification.calibration import fit_temperature, log_softmax
from bc_lightning.identification.likelihood import (
    FULL,
    clone_logits,
    identification,
    prefix_scores,
    selected_loglik,
    sticky_loglik,
    unigram_logp,
)
from bc_lightning.identification.roster import RosterEntry, parse_roster
from bc_lightning.recorded_paths import portable_path, read_results_json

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
    c.player = OmegaConf.create(entry.config)
    c.paths.output_dir = str(out_dir / "clones" / entry.name)
    c.seed = int(cfg.seed) + k
    last = out_dir / "clones" / entry.name / "checkpoints" / "last.ckpt"
    c.ckpt_path = str(last) if last.is_file() else None  # a killed clone resumes where it stopped
    return c


def heldout_protocol(cfg: DictConfig, k: int) -> Protocol:
    from bc_lightning.evaluation.algorithm1 import Condition

    cond = Condition.from_config(cfg.eval.heldout)
    return replace(cond, seed=cond.seed + k).protocol()


def _train_or_reuse(ccfg: DictConfig, entry: RosterEntry, player) -> dict:
    from bc_lightning.training import train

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


def _write_json(path: Path, obj) -> None:
    from bc_lightning.data.store import atomic_write_json

    atomic_write_json(path, obj)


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


def run_identification(cfg: DictConfig) -> dict:
    """The whole pipeline; writes ``identify.json``, ``identify.md``, figures and TensorBoard in the run folder."""
    from hydra.utils import instantiate

    from bc_lightning.data.datamodule import StackDataset
    from bc_lightning.data.dataset_builder import ensure_dataset
    from bc_lightning.data.dataset_builder import training_seeds
    from bc_lightning.evaluation.algorithm1 import Condition, check_seeds, evaluate
    from bc_lightning.games import check_game, n_actions
    from bc_lightning.identification import identify_outputs
    from bc_lightning.models import load_imitator
    from bc_lightning.players.player_interface import check_player_fits
    from bc_lightning.data.datamodule_factory import build_datamodule

    t_start = time.time()
    check_identify(cfg)
    game = check_game(cfg.game.name)
    na = n_actions(game)
    icfg = cfg.identify
    out_dir = Path(cfg.paths.output_dir)
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg.torch_threads))
    lengths = [int(n) for n in icfg.lengths]

    # ---- everything that can be wrong with the input is checked before the first step is played
    roster = parse_roster(OmegaConf.to_container(cfg.players, resolve=True), game, na, str(cfg.paths.cache_dir))
    players = []
    for e in roster:
        p = instantiate(e.config)
        check_player_fits(p, game, na)
        players.append(p)
    ccfgs = [clone_config(cfg, e, k, out_dir) for k, e in enumerate(roster)]
    for c in ccfgs:  # each clone's whole training config, as train checks its own, before any clone trains
        check_train(c)
    seeds: set[int] = set()
    for c, p in zip(ccfgs, players, strict=True):
        seeds |= training_seeds(c, p)
    cross_cond = Condition.from_config(cfg.eval.interpolatory)
    held_cond = Condition.from_config(cfg.eval.heldout)
    for k in range(len(roster)):
        check_seeds(replace(held_cond, seed=held_cond.seed + k), seeds, force=bool(icfg.force))
    if icfg.cross_imitation:
        check_seeds(cross_cond, seeds, force=bool(icfg.force))
    out_dir.mkdir(parents=True, exist_ok=True)
    cards = [player_card(e, p) for e, p in zip(roster, players, strict=True)]
    (out_dir / "players").mkdir(exist_ok=True)
    for c in cards:
        if "card_file" in c:
            shutil.copyfile(c["card_file"], out_dir / "players" / f"{c['name']}.json")
    walls: dict[str, float] = {}

    # ---- 1-2. datasets, clones, temperatures, action frequencies
    t0 = time.time()
    clones, temps, freqs, per_player = [], [], [], []
    for k, (e, p, c) in enumerate(zip(roster, players, ccfgs, strict=True)):
        log.info("player %d/%d %s: data and clone", k + 1, len(roster), e.name)
        res = _train_or_reuse(c, e, p)
        model = load_imitator(res["checkpoints"]["best"], game=game, n_actions=na)
        dm, info = build_datamodule(c, p)
        logits, labels = _val_logits(model, dm)
        temp = fit_temperature(logits, labels) if icfg.calibrate else 1.0
        clones.append(model)
        temps.append(temp)
        freqs.append(dm.train_set.actions)
        per_player.append({
            "dataset": info["dataset_dir"], **dm.counts(),
            "clone_run": c.paths.output_dir, "clone_checkpoint": res["checkpoints"]["best"],
            "clone_val_acc": res.get("val_acc_best"), "temperature": temp,
            "val_nll_raw": _nll(logits, labels, 1.0), "val_nll_scaled": _nll(logits, labels, temp),
            "action_freq": (np.bincount(dm.train_set.actions, minlength=na) / max(len(dm.train_set.actions), 1)).tolist(),
            "mean_return_raw": info["summary"]["mean_return_raw"],
            "clone_wall_time_s": res.get("wall_time_s"),
        })
        log.info("%s: clone val acc %s, T = %.3g", e.name, res.get("val_acc_best"), temp)
    walls["data_and_clones_s"] = round(time.time() - t0, 1)

    # ---- 3. held-out trajectories
    t0 = time.time()
    held = []
    for k, p in enumerate(players):
        reader, info = ensure_dataset(game, p, heldout_protocol(cfg, k), cfg.data.cache_root, n_envs=int(icfg.n_envs),
                                      workers=int(icfg.workers), verify=cfg.data.verify)
        held.append(reader)
        per_player[k]["heldout_dataset"] = info["dataset_dir"]
        per_player[k]["heldout_trajectories"] = len(reader)
        per_player[k]["heldout_steps"] = info["summary"]["steps"]
        per_player[k]["heldout_mean_length"] = info["summary"]["steps"] / max(len(reader), 1)
    walls["heldout_s"] = round(time.time() - t0, 1)

    # ---- 4-5. scores and identification
    t0 = time.time()
    sticky = float(held_cond.rules.sticky_p)
    scores = {m: {n: [] for n in [*lengths, FULL]} for m in METHODS}
    truth, traj_len = [], []
    uni = [unigram_logp(f, na, 1)[0] for f in freqs]
    for j, reader in enumerate(held):
        for i in range(len(reader)):
            rec = reader.records[i]
            L = int(rec["length"])
            obs, sel = StackDataset(reader, [i])[np.arange(L)]
            sel = sel.numpy()
            taken = reader.trajectory(i).labels["taken"].astype(np.int64)
            prev_known = int(rec["random_actions"]) > 0
            row = {m: [] for m in METHODS}
            for k, model in enumerate(clones):
                logits = clone_logits(model, obs)
                lp_raw = log_softmax(logits)
                lp = log_softmax(logits / temps[k])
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
            for m in METHODS:
                for n in [*lengths, FULL]:
                    scores[m][n].append([r[n] for r in row[m]])
            truth.append(j)
            traj_len.append(L)
    truth_a = np.asarray(truth)
    accuracy, confusion = {}, {}
    for m in METHODS:
        accuracy[m] = {}
        for n in [*lengths, FULL]:
            acc, conf = identification(np.asarray(scores[m][n]), truth_a)
            accuracy[m][str(n)] = acc
            if n == FULL:
                confusion[m] = conf.tolist()
    walls["scoring_s"] = round(time.time() - t0, 1)

    # ---- cross-imitation: clone k's Algorithm-1 accuracy when player j drives
    t0 = time.time()
    cross = None
    if icfg.cross_imitation:
        named = {e.name: m for e, m in zip(roster, clones, strict=True)}
        cross = []
        for j, (e, p) in enumerate(zip(roster, players, strict=True)):
            cache = out_dir / "cross" / f"{e.name}.json"
            got = json.loads(cache.read_text()) if cache.is_file() else None
            if not got or list(got.get("clones", {})) != list(named) or got.get("condition") != OmegaConf.to_container(cfg.eval.interpolatory):
                res = evaluate(p, named, game, cross_cond, n_envs=int(icfg.n_envs), workers=int(icfg.workers),
                               training_seeds=seeds, force=bool(icfg.force))
                got = {"driver": e.name, "condition": OmegaConf.to_container(cfg.eval.interpolatory),
                       "clones": {n: {"mean": r["mean"], "se2": r["se2"], "steps": r["steps"],
                                      "player_score_mean": r["player_score_mean"]} for n, r in res.items()}}
                cache.parent.mkdir(exist_ok=True)
                _write_json(cache, got)
            cross.append([got["clones"][n]["mean"] for n in named])
            per_player[j]["cross_player_score_mean"] = next(iter(got["clones"].values()))["player_score_mean"]
    walls["cross_imitation_s"] = round(time.time() - t0, 1)

    # ---- the Combined VAE on the pooled data (the latent space coloured by player)
    pooled = None
    if icfg.pooled_vae:
        t0 = time.time()
        pooled = train_pooled_vae(cfg, ccfgs, players, out_dir)
        walls["pooled_vae_s"] = round(time.time() - t0, 1)
    walls["total_s"] = round(time.time() - t_start, 1)

    k_players = len(roster)
    result = {
        "game": game,
        "K": k_players,
        "players": [{**c, **pp} for c, pp in zip(cards, per_player, strict=True)],
        "model": str(clones[0].hparams.get("model_name")),
        "lengths": [*lengths, FULL],
        "methods": METHODS,
        "accuracy": accuracy,
        "chance": 1.0 / k_players,
        "confusion_full": confusion,
        "heldout": {"trajectories": len(truth), "mean_length": float(np.mean(traj_len)) if traj_len else 0.0,
                    "condition": OmegaConf.to_container(cfg.eval.heldout)},
        "cross_imitation": {"matrix": cross, "rows": "driver (player j)", "cols": "clone k",
                            "condition": OmegaConf.to_container(cfg.eval.interpolatory)} if cross is not None else None,
        "pooled_vae": pooled,
        "label": _label(cfg),
        "seed": int(cfg.seed),
        "wall_times": walls,
    }
    identify_outputs.write_outputs(result, out_dir, [e.name for e in roster], game)
    return result


def _label(cfg: DictConfig) -> str | None:
    """The clones' and the cross-imitation's departures from the paper's protocol (the held-out
    identification trajectories have no counterpart in the paper)."""
    from bc_lightning.paper import protocol_deviations

    lc = copy.deepcopy(cfg)
    OmegaConf.set_struct(lc, False)
    lc.eval = {"interpolatory": cfg.eval.interpolatory} if cfg.identify.cross_imitation else {}
    out = [d.replace("interpolatory ", "cross-imitation ", 1) if d.startswith("interpolatory ") else d
           for d in protocol_deviations(lc)]
    return "; ".join(out) or None


def _nll(logits: np.ndarray, labels: np.ndarray, t: float) -> float | None:
    from bc_lightning.identification.calibration import nll

    return nll(logits, labels, t) if len(labels) else None


def train_pooled_vae(cfg: DictConfig, ccfgs: list[DictConfig], players: list, out_dir: Path) -> dict:
    """Fit the Combined VAE (``identify.pooled_model``) on all players' training splits pooled."""
    import lightning as L

    from bc_lightning.data.datamodule_factory import build_datamodule
    from bc_lightning.identification.pooled import PooledDataModule
    from bc_lightning.training import fit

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
    _write_json(best, got)
    return got
