"""``python -m bc_lightning.evaluate game=Breakout checkpoints=[a.ckpt,b.ckpt]``.

Evaluates saved imitators of any of the three models side by side by Algorithm 1, on the same
episodes, and writes ``results.json``, ``eval_per_episode.csv`` and confusion PNGs.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from bc_lightning import conf_dir
from bc_lightning.cli_errors import cli_errors, run_cli
from bc_lightning.config_checks import check_evaluate
from bc_lightning.console import quiet_console, rerun_command
from bc_lightning.paper import join_label, protocol_deviations
from bc_lightning.data.dataset_builder import training_seeds
from bc_lightning.results_format import write_results_json
from bc_lightning.utils import sha256_file

log = logging.getLogger(__name__)


def _kept_path(out_dir: Path, cname: str) -> Path:
    return out_dir / "conditions" / f"{cname}.json"


def _condition_key(cfg: DictConfig, cname: str, paths: dict[str, str], player) -> dict:
    """What a condition's results depend on (never n_envs or workers, which change no result): a
    kept file is reused only when all of it matches."""
    return {"checkpoints": {n: sha256_file(p) for n, p in paths.items()}, "player": player.identity,
            "condition": OmegaConf.to_container(cfg.eval[cname], resolve=True),
            "driver": str(cfg.eval.get("driver", "player")), "full_games": int(cfg.eval.get("full_games", 10))}


def _keep_condition(out_dir: Path, cname: str, key: dict, res: dict) -> None:
    """Write one finished condition's results (per episode included) whole, as soon as it completes."""
    from bc_lightning.data.store import atomic_write_json

    path = _kept_path(out_dir, cname)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, json.loads(json.dumps({"key": key, "results": res}, default=_plain)))


def _plain(x):
    """numpy scalars and arrays as JSON."""
    return x.tolist() if hasattr(x, "tolist") else str(x)


def _kept_condition(out_dir: Path, cname: str, key: dict) -> dict | None:
    """The results an earlier, interrupted run of the same command kept for ``cname``, else None."""
    path = _kept_path(out_dir, cname)
    try:
        kept = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return kept["results"] if kept.get("key") == json.loads(json.dumps(key, default=_plain)) else None


def _say_what_was_kept(out_dir: Path, done: list[str], left: list[str]) -> None:
    """On Ctrl-C: what is kept, and the command that completes the rest."""
    if done:
        log.warning("interrupted: kept %s in %s; the same command completes %s: %s", ", ".join(done),
                    out_dir / "conditions", ", ".join(left), rerun_command("evaluate", out_dir))
    else:
        log.warning("interrupted before any condition finished: nothing kept")


def _load_imitators(cfg: DictConfig, game: str) -> tuple[dict, dict, dict]:
    """``(imitators, paths, provenance)`` by name (``cnn``, ``cnn_2``, ...), every file loaded before play."""
    from bc_lightning.games import n_actions
    from bc_lightning.models import checkpoint_provenance, load_imitator
    from bc_lightning.models.shipped import resolve_imitator_path

    imitators, paths, prov = {}, {}, {}
    given = [resolve_imitator_path(str(c), game) for c in cfg.checkpoints]
    for p in [os.path.abspath(os.path.expanduser(c)) for c in given]:
        m = load_imitator(p, game=game, n_actions=n_actions(game))
        base = name = str(m.hparams.get("model_name"))
        k = 2
        while name in imitators:
            name, k = f"{base}_{k}", k + 1
        imitators[name], paths[name], prov[name] = m, str(p), checkpoint_provenance(p)
        log.info("%s: %s weights (epoch %s) from %s", name, prov[name]["weights"], prov[name]["epoch"], p)
    return imitators, paths, prov


def evaluate_checkpoints(cfg: DictConfig) -> dict:
    check_evaluate(cfg)  # every value, before any heavy import or expensive work
    from hydra.utils import instantiate

    from bc_lightning.evaluation.algorithm1 import (
        Condition,
        check_seeds,
        confusion_figure,
        evaluate,
        summary_row,
        write_per_episode_csv,
    )
    from bc_lightning.games import action_labels, check_game
    from bc_lightning.players import player_record

    game = check_game(cfg.game.name)
    log.info("run folder: %s", cfg.paths.output_dir)
    imitators, paths, prov = _load_imitators(cfg, game)
    player = instantiate(cfg.player)
    seeds = training_seeds(cfg, player)
    out_dir = Path(cfg.paths.output_dir)
    labels = action_labels(game)
    conds = {cname: Condition.from_config(cfg.eval[cname]) for cname in cfg.conditions}
    for cond in conds.values():  # every condition before the first episode, with the data's own seeds
        check_seeds(cond, seeds, force=cfg.force)
    per: dict[str, dict] = {n: {} for n in imitators}
    done: list[str] = []
    for cname, cond in conds.items():
        key = _condition_key(cfg, cname, paths, player)
        res = _kept_condition(out_dir, cname, key)
        if res is None:
            try:
                res = evaluate(player, imitators, game, cond, n_envs=cfg.n_envs, workers=cfg.workers,
                               env_backend=cfg.env_backend,
                               training_seeds=seeds, force=cfg.force, driver=cfg.eval.get("driver", "player"),
                               full_games=int(cfg.eval.get("full_games", 10)))
            except KeyboardInterrupt:
                _say_what_was_kept(out_dir, done, [c for c in conds if c not in done])
                raise
            _keep_condition(out_dir, cname, key, res)
        else:
            log.info("%s: kept from an earlier run of this command (%s)", cname, _kept_path(out_dir, cname))
        done.append(cname)
        for n, r in res.items():
            per[n][cname] = {**r, "weights": prov[n]["weights"]}
            confusion_figure(r["confusion"], labels, f"{n} {cname}").savefig(out_dir / f"confusion_{n}_{cname}.png")
    write_per_episode_csv(out_dir / "eval_per_episode.csv", per)
    results = {
        "game": game,
        "player": player_record(player),
        "label": join_label(protocol_deviations(cfg, training=False, player=player,
                                                conditions={c: cfg.eval[c] for c in cfg.conditions})),
        "imitators": {
            n: {"model": str(imitators[n].hparams.get("model_name")), "checkpoint": paths[n], **prov[n],
                **{c: {**summary_row(r), "actions": labels} for c, r in per[n].items()}}
            for n in imitators
        },
    }
    write_results_json(out_dir / "results.json", results)
    return results


def format_table(results: dict) -> str:
    conds = [c for c in ("interpolatory", "extrapolatory") if any(c in v for v in results["imitators"].values())]
    head = ("| imitator | weights | " + " | ".join(f"{c} (% ± 2SE)" for c in conds)
            + " | ceiling % | accuracy / ceiling | KL nats/step | non-repeated | episodes | player score |")
    lines = [head, "|" + "---|" * (len(conds) + 8)]
    for n, v in results["imitators"].items():
        cells = [f"{100 * v[c]['mean']:.1f} ± {100 * v[c]['se2']:.1f}" for c in conds]
        cells += [" / ".join(fmt(v[c].get(k)) for c in conds) for k, fmt in (
            ("ceiling_mean", lambda x: "—" if x is None else f"{100 * x:.1f}"),
            ("accuracy_over_ceiling", lambda x: "—" if x is None else f"{x:.3f}"),
            ("kl_mean", lambda x: "—" if x is None else f"{x:.3f}"))]
        nr = " / ".join(f"{100 * v[c]['nonrepeated_mean']:.1f}" for c in conds)
        eps = " / ".join(str(v[c]["episodes"]) for c in conds)
        score = " / ".join(f"{v[c]['player_score_mean']:.1f}" for c in conds)
        which = f"{v.get('weights', 'unknown')} (epoch {v.get('epoch')})"
        lines.append(f"| {n} | {which} | " + " | ".join(cells) + f" | {nr} | {eps} | {score} |")
    clones = [(n, c, v[c]["clone_score"]) for n, v in results["imitators"].items() for c in conds if "clone_score" in v[c]]
    if clones:
        lines += ["", "The clone at the controls (eval.driver=imitator), mean raw score, clone vs player on the same seeds:", "",
                  "| imitator | condition | clone, first life | player, first life | clone, full game | player, full game |",
                  "|---|---|---|---|---|---|"]
        for n, c, s in clones:
            lines.append(f"| {n} | {c} | {s['first_life_mean']:.2f} | {s['player_first_life_mean']:.2f} | "
                         f"{s['full_game_mean']:.1f} ± {s['full_game_std']:.1f} | "
                         f"{s['player_full_game_mean']:.1f} ± {s['player_full_game_std']:.1f} |")
    return "\n".join(lines)


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="evaluate")
def main(cfg: DictConfig) -> None:
    quiet_console()
    with cli_errors(cfg):
        results = evaluate_checkpoints(cfg)
    print(format_table(results))
    print(f"results: {Path(cfg.paths.output_dir) / 'results.json'}")


if __name__ == "__main__":
    run_cli(main, "evaluate")
