"""Every config value checked when a command starts, and the one CLI error handler.

Each entry point calls its ``check_*`` function before any expensive work (loading a player,
generating data, training), so a bad value fails in the first second with one line that names
the value and the fix, instead of a traceback minutes later. :func:`cli_errors` turns the
errors the project expects into that one line and exit code 2; ``HYDRA_FULL_ERROR=1`` shows
the full traceback instead, and Ctrl-C exits quietly.
"""

from __future__ import annotations

import errno
import math
import os
import re
import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from bc_lightning.env_rules import PAPER_RULES
from bc_lightning.players.play_mode import PlayMode
from bc_lightning.utils import not_a_file

#: Exit code of an error the project expects (a bad value, a bad file), as argparse uses.
USER_ERROR_EXIT = 2
#: Exit code after Ctrl-C (128 + SIGINT), as shells report it.
INTERRUPT_EXIT = 130

PRECISIONS = ("32-true", "32", "64-true", "64", "16-mixed", "16", "bf16-mixed", "bf16", "16-true", "bf16-true",
              "transformer-engine", "transformer-engine-float16")
ACCELERATORS = ("auto", "cpu", "gpu", "cuda", "mps", "tpu")
VERIFY = ("full", "size", "none")


class ConfigError(ValueError):
    """A config value is out of range or of the wrong type; the message names it and the fix."""


# --- small typed getters: each names the key, the bad value and what is allowed ---------------

def _get(cfg: DictConfig, key: str) -> Any:
    """The value at dotted ``key``; ConfigError when it is absent or still ``???``."""
    parent, _, leaf = key.rpartition(".")
    node = OmegaConf.select(cfg, parent, default=None) if parent else cfg
    # ``in`` is False for a mandatory ``???`` value, so that is asked first.
    if isinstance(node, DictConfig) and OmegaConf.is_missing(node, leaf):
        raise ConfigError(f"{key} is required: pass {key}=<value> on the command line.")
    if not isinstance(node, DictConfig) or leaf not in node:
        raise ConfigError(f"{key} is missing from the config; restore it (see conf/ for its default).")
    return node[leaf]


def _bad(key: str, value: Any, want: str) -> ConfigError:
    return ConfigError(f"{key}={value!r} is invalid; fix: set {key} to {want}.")


def check_int(cfg: DictConfig, key: str, lo: int | None = None, *, none_ok: bool = False, hint: str = "") -> int | None:
    """``cfg[key]`` as an int >= ``lo`` (or None when ``none_ok``); else ConfigError."""
    value = _get(cfg, key)
    if value is None and none_ok:
        return None
    want = "an integer" + (f" >= {lo}" if lo is not None else "") + (" or null" if none_ok else "") + hint
    if isinstance(value, bool) or not isinstance(value, int) or (lo is not None and value < lo):
        raise _bad(key, value, want)
    return value


def check_float(cfg: DictConfig, key: str, lo: float, hi: float | None = None, *, lo_open: bool = False,
                hi_open: bool = False, hint: str = "") -> float:
    """``cfg[key]`` as a finite number in the interval [lo, hi] (bounds open where asked); else ConfigError.

    Infinity is refused too: no setting of this project means anything at inf (``model.alpha=inf``
    used to pass and the run died at its first step, blaming the learning rate)."""
    value = _get(cfg, key)
    lb, hb = "(" if lo_open else "[", ")" if hi_open else "]"
    want = f"a finite number in {lb}{lo}, {'inf' if hi is None else hi}{hb}{hint}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _bad(key, value, want)
    v = float(value)
    if not math.isfinite(v) or v < lo or (lo_open and v == lo) or (hi is not None and (v > hi or (hi_open and v == hi))):
        raise _bad(key, value, want)
    return v


def check_bool(cfg: DictConfig, key: str) -> bool:
    value = _get(cfg, key)
    if not isinstance(value, bool):
        raise _bad(key, value, "true or false")
    return value


def check_choice(cfg: DictConfig, key: str, choices: tuple, *, none_ok: bool = False):
    value = _get(cfg, key)
    if value is None and none_ok:
        return None
    if value not in choices:
        raise ConfigError(f"{key}={value!r} is invalid: choose one of {', '.join(map(str, choices))}.")
    return value


def check_conditions(cfg: DictConfig, key: str) -> list[tuple[int, int]]:
    """A start mix: a non-empty list of ``[random_actions >= 0, share >= 1]`` pairs."""
    value = _get(cfg, key)
    raw = OmegaConf.to_container(value) if OmegaConf.is_config(value) else value
    ok = isinstance(raw, list) and raw and all(
        isinstance(c, list) and len(c) == 2 and all(isinstance(x, int) and not isinstance(x, bool) for x in c)
        and c[0] >= 0 and c[1] >= 1 for c in raw)
    if not ok:
        raise ConfigError(f"{key}={raw!r} is invalid: a start mix is a list of [random_actions >= 0, share >= 1] "
                          f"pairs. Set for example {key}=[[0,4],[75,1],[100,1]].")
    return [tuple(c) for c in raw]


# --- blocks shared by several commands -----------------------------------------------------------


def check_game_cfg(cfg: DictConfig) -> str:
    from bc_lightning.games import GAMES, check_game

    game = check_game(_get(cfg, "game.name"))
    n = OmegaConf.select(cfg, "game.n_actions", default=None)
    if n is not None and n != GAMES[game]:
        raise ConfigError(f"game.n_actions={n!r} is invalid: {game}'s minimal action set has {GAMES[game]} actions. "
                          "Leave game.n_actions at its default.")
    return game


def check_protocol(cfg: DictConfig, key: str, count: str, unit: str) -> None:
    """A data protocol (``count``: 'trajectories') or an evaluation condition (``count``: 'episodes')."""
    check_int(cfg, f"{key}.{count}", 1, hint=f" (the paper uses 300 {count})")
    check_conditions(cfg, f"{key}.conditions")
    _check_rule_values(cfg, key, unit)
    check_int(cfg, f"{key}.seed", 0)


def _check_rule_values(cfg: DictConfig, key: str, unit: str) -> None:
    """The three rule values under ``key`` (``rules``, ``data.protocol`` or ``eval.<condition>``)."""
    check_float(cfg, f"{key}.sticky_p", 0.0, 1.0, hi_open=True, hint=" (the paper's 0.25)")
    check_bool(cfg, f"{key}.terminal_on_life_loss")
    check_int(cfg, f"{key}.max_steps", 1, hint=f" (recorded steps per {unit}; the paper caps at {PAPER_RULES.max_steps})")


def check_rules(cfg: DictConfig) -> None:
    """``rules.*`` (conf/rules), which the protocol and the conditions take: named as the user typed them."""
    _check_rule_values(cfg, "rules", "episode")


def check_data(cfg: DictConfig, *, training: bool) -> None:
    """``data.*``: generation, protocol, split and loading (and the ``rules`` they take)."""
    if "rules" in cfg:
        check_rules(cfg)
    check_choice(cfg, "data.verify", VERIFY)
    check_int(cfg, "data.n_envs", 1, hint=" (environments in lockstep)")
    check_int(cfg, "data.workers", 0, hint=" (0 steps the emulators in this process)")
    _check_cache_root(cfg)
    check_protocol(cfg, "data.protocol", "trajectories", "trajectory")
    if not training:
        return
    check_float(cfg, "data.split.val_fraction", 0.0, 1.0, lo_open=True, hi_open=True, hint=" (the paper's 0.2)")
    check_int(cfg, "data.split.seed", 0)
    check_int(cfg, "data.train_trajectories", 1, none_ok=True)
    check_int(cfg, "data.batch_size", 1, hint=" (the paper's 32)")
    check_int(cfg, "data.num_workers", 0)
    check_bool(cfg, "data.pin_memory")
    check_int(cfg, "data.shuffle_seed", 0)
    from bc_lightning.data.protocol import Protocol
    from bc_lightning.data.store import DatasetError

    # The split's own check (every start condition must give up some validation trajectories).
    from bc_lightning.data.datamodule import split_trajectories

    protocol = Protocol.from_config(cfg.data.protocol)
    pseudo = [{"index": s.index, "random_actions": s.random_actions} for s in protocol.specs()]
    try:
        split_trajectories(pseudo, base=protocol.trajectories, val_fraction=cfg.data.split.val_fraction,
                           seed=cfg.data.split.seed)
    except DatasetError as e:
        raise ConfigError(f"data.protocol.trajectories={cfg.data.protocol.trajectories} with "
                          f"data.split.val_fraction={cfg.data.split.val_fraction}: {e}") from None


def _check_cache_root(cfg: DictConfig) -> None:
    value = _get(cfg, "data.cache_root")
    if not isinstance(value, str) or not value:
        raise _bad("data.cache_root", value, "a folder path")
    p = Path(value).expanduser()
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        raise ConfigError(f"data.cache_root={value!r} is invalid: {p} is a file, not a folder. "
                          "Set data.cache_root=<folder>.")
    # A read-only cache_root can still serve complete datasets (checked when the dataset opens).


def _eval_conditions(cfg: DictConfig) -> list[str]:
    """The evaluation conditions under ``eval`` (its other keys, ``driver`` and ``full_games``, are options)."""
    return [k for k, v in (cfg.get("eval") or {}).items() if isinstance(v, Mapping) or OmegaConf.is_dict(v)]


def check_driver(cfg: DictConfig) -> None:
    """``eval.driver`` (who is at the controls in Algorithm 1) and its full-game count."""
    if "driver" in (cfg.get("eval") or {}):
        check_choice(cfg, "eval.driver", ("player", "imitator"))
    if "full_games" in (cfg.get("eval") or {}):
        check_int(cfg, "eval.full_games", 1)


def check_eval_condition(cfg: DictConfig, key: str) -> None:
    check_protocol(cfg, key, "episodes", "episode")
    name = _get(cfg, f"{key}.name")
    if not isinstance(name, str) or not name:
        raise _bad(f"{key}.name", name, "a condition name")


def check_eval_seeds(cfg: DictConfig, conditions: Mapping[str, Any], *, force: bool, trajectories: int) -> None:
    """Refuse evaluation seeds that replay training trajectories, before anything is trained."""
    from bc_lightning.data.protocol import Protocol
    from bc_lightning.evaluation.algorithm1 import Condition, SeedOverlapError, check_seeds

    protocol = Protocol.from_config(cfg.data.protocol)
    # Datasets grow for Fig. 3, so look well beyond today's count, as the evaluate command does.
    seeds = {s.seed for s in protocol.specs(max(trajectories, 2000))}
    for c in conditions.values():
        cond = Condition.from_config(c)
        try:
            check_seeds(cond, seeds, force=force)
        except SeedOverlapError as e:
            raise ConfigError(f"eval.{cond.name}.seed={cond.seed} (with data.protocol.seed={protocol.seed}): {e}") from None


def check_player_cfg(cfg: DictConfig) -> None:
    target = str(_get(cfg, "player._target_"))
    if target.endswith("load_file"):
        path = _get(cfg, "player.path")
        if not path:
            raise ConfigError("player=file needs player.path=<agent.zip>.")
        if why := not_a_file(str(path)):
            raise ConfigError(f"player.path={path!r} is invalid: {why}. Give the path of an SB3 agent .zip or SB2 "
                              "zoo .pkl file.")
    # The play mode's own checks (PlayMode.__post_init__), before the player file is read.
    try:
        PlayMode.from_args(*(OmegaConf.select(cfg, f"player.{k}", default=None) for k in ("policy", "temperature",
                                                                                        "epsilon")))
    except (ValueError, TypeError) as e:
        raise ConfigError(str(e)) from None
    pin = OmegaConf.select(cfg, "player.sha256", default=None)
    if pin is not None and not re.fullmatch(r"[0-9a-fA-F]{64}", str(pin)):
        raise ConfigError(f"player.sha256={pin!r} is invalid: a sha256 is 64 hex digits (sha256sum <file> prints it). "
                          "Give the whole digest, or null for no pin.")


def check_workers(cfg: DictConfig, prefix: str) -> None:
    check_int(cfg, f"{prefix}n_envs", 1, hint=" (environments in lockstep)")
    check_int(cfg, f"{prefix}workers", 0, hint=" (0 steps the emulators in this process)")


# --- the model, the trainer and checkpoints --------------------------------------------------------


def model_name_of(cfg: DictConfig) -> str:
    """``combined``, ``cnn`` or ``separate`` from ``model._target_``; ConfigError for anything else."""
    from bc_lightning.models import MODELS

    target = str(_get(cfg, "model._target_"))
    for name, cls in MODELS.items():
        if target.rsplit(".", 1)[-1] == cls.__name__:
            return name
    raise ConfigError(f"model._target_={target!r} is invalid: choose model=combined, model=cnn or model=separate.")


def check_model(cfg: DictConfig) -> str:
    name = model_name_of(cfg)
    m = cfg.model
    for key in m:
        if key == "_target_":
            continue
        full = f"model.{key}"
        if key.endswith("lr"):
            check_float(cfg, full, 0.0, lo_open=True, hint=" (a learning rate)")
        elif key.endswith("l2") or key == "alpha":
            check_float(cfg, full, 0.0)
        elif key in ("latent_dim", "predictor_hidden", "vae_epochs", "predictor_epochs"):
            check_int(cfg, full, 1)
        elif key == "predict_from_mean":
            check_bool(cfg, full)
    if m.get("n_actions") is not None and m.n_actions != cfg.game.n_actions:
        raise ConfigError(f"model.n_actions={m.n_actions!r} does not fit {cfg.game.name}'s {cfg.game.n_actions} "
                          "actions. Leave model.n_actions at its default.")
    return name


def check_trainer(cfg: DictConfig, model_name: str) -> None:
    check_int(cfg, "epochs", 1, hint=" (the paper's 20)")
    max_epochs = check_int(cfg, "trainer.max_epochs", 1, hint=" (the paper's 20)")
    for key in ("trainer.limit_train_batches", "trainer.limit_val_batches"):
        v = OmegaConf.select(cfg, key, default=None)
        ok = v is None or (isinstance(v, int) and not isinstance(v, bool) and v >= 1) or (
            isinstance(v, float) and 0.0 < v <= 1.0)
        if not ok:
            raise _bad(key, v, "a batch count >= 1, a fraction in (0, 1], or null for all batches")
    fdr = OmegaConf.select(cfg, "trainer.fast_dev_run", default=False)
    if not (isinstance(fdr, bool) or (isinstance(fdr, int) and fdr >= 0)):
        raise _bad("trainer.fast_dev_run", fdr, "true, false or a batch count >= 1")
    precision = str(OmegaConf.select(cfg, "trainer.precision", default="32-true"))
    if precision not in PRECISIONS:
        raise ConfigError(f"trainer.precision={precision!r} is invalid: choose one of {', '.join(PRECISIONS[:8])} "
                          "(the paper trained in 32-true; bf16-mixed is faster on CPUs with bf16 units).")
    acc = OmegaConf.select(cfg, "trainer.accelerator", default="auto")
    if acc not in ACCELERATORS:
        raise ConfigError(f"trainer.accelerator={acc!r} is invalid: choose one of {', '.join(ACCELERATORS)}.")
    if OmegaConf.select(cfg, "trainer.log_every_n_steps", default=None) is not None:
        check_int(cfg, "trainer.log_every_n_steps", 1)
    if model_name == "separate":
        total = int(cfg.model.vae_epochs) + int(cfg.model.predictor_epochs)
        if max_epochs not in (total, cfg.epochs):
            raise ConfigError(
                f"trainer.max_epochs={max_epochs} does not fit model=separate, which trains model.vae_epochs + "
                f"model.predictor_epochs = {total} epochs. Set epochs=<n> (n + n stages) instead, or the two stage "
                "counts.")


def check_ckpt(path: str | Path, cfg: DictConfig, model_name: str, what: str | None = None) -> None:
    """A checkpoint to resume must be an imitator checkpoint of the configured model, game and size."""

    what = what or f"ckpt_path={str(path)!r}"
    p = Path(path).expanduser()
    if why := not_a_file(p):
        raise ConfigError(f"{what} is invalid: {why}. Give a .ckpt file, or ckpt_path=last.")
    from bc_lightning.checkpoint_io import load_checkpoint

    # The one safe reader: its error names the file and says whether it carries code or is corrupt.
    hp = load_checkpoint(p).get("hyper_parameters") or {}
    if hp.get("model_name") != model_name or hp.get("game") != cfg.game.name:
        raise ConfigError(
            f"{what} is a {hp.get('model_name')} checkpoint for {hp.get('game')}, but this run trains "
            f"model={model_name} on {cfg.game.name}. Pass model={hp.get('model_name')} game={hp.get('game')}, or "
            "another checkpoint.")
    differ = [f"{k}={hp[k]!r} (config {cfg.model[k]!r})" for k in cfg.model
              if k != "_target_" and k in hp and hp[k] != cfg.model[k] and not k.endswith("epochs")]
    shape = [d for d in differ if d.split("=")[0] in ("latent_dim", "predictor_hidden", "n_actions")]
    if shape:
        raise ConfigError(f"{what} was trained with {', '.join(shape)}; its weights do not fit. "
                          "Pass the checkpoint's values (e.g. model.latent_dim=...), or another checkpoint.")


# --- one function per command ----------------------------------------------------------------------


def check_train(cfg: DictConfig) -> None:
    """Everything ``python -m bc_lightning.train`` reads, the evaluation conditions included."""
    check_game_cfg(cfg)
    check_int(cfg, "seed", 0)
    check_int(cfg, "torch_threads", 1, none_ok=True)
    check_float(cfg, "checkpoint_every_min", 0.0, lo_open=True, hint=" (minutes between in-epoch saves of last.ckpt)")
    check_player_cfg(cfg)
    check_data(cfg, training=True)
    name = check_model(cfg)
    check_trainer(cfg, name)
    callbacks = cfg.get("callbacks") or {}
    alg1 = callbacks.get("algorithm1")
    # Only a callback with a _target_ is instantiated (an experiment's overrides of a removed one,
    # e.g. identify's `algorithm1: null` under experiment=quick, leave a bare dict that does nothing).
    if alg1 is not None and "_target_" in alg1:
        check_workers(cfg, "callbacks.algorithm1.")
        check_int(cfg, "callbacks.algorithm1.every_n_epochs", 0)
        check_int(cfg, "callbacks.algorithm1.periodic_episodes", 1)
        force = check_bool(cfg, "callbacks.algorithm1.force")
        check_driver(cfg)
        for c in _eval_conditions(cfg):  # what users override; the callback's conditions point here
            check_eval_condition(cfg, f"eval.{c}")
        conds = alg1.conditions
        for c in conds:
            check_eval_condition(cfg, f"callbacks.algorithm1.conditions.{c}")
        from bc_lightning.data.protocol import Protocol
        from bc_lightning.data.datamodule_factory import trajectories_needed

        need = trajectories_needed(Protocol.from_config(cfg.data.protocol), cfg.data.split, cfg.data.train_trajectories)
        check_eval_seeds(cfg, conds, force=force, trajectories=need)
    ckpt = cfg.get("ckpt_path")
    if ckpt == "last":
        try:
            last = Path(cfg.paths.output_dir) / "checkpoints" / "last.ckpt"
        except Exception:  # noqa: BLE001 - no run folder outside a Hydra run: nothing to resume yet
            last = None
        if last is not None and last.is_file():
            check_ckpt(last, cfg, name, what=f"ckpt_path=last ({last})")
    elif ckpt is not None:
        check_ckpt(ckpt, cfg, name)


def check_generate(cfg: DictConfig) -> None:
    check_game_cfg(cfg)
    check_player_cfg(cfg)
    check_data(cfg, training=False)
    check_int(cfg, "trajectories", 1, none_ok=True, hint=" (default: data.protocol.trajectories)")


def _imitator_path(cfg: DictConfig, spec) -> str:
    """The file an imitator setting names: a path, or ``embedded`` for the game's shipped one."""
    from bc_lightning.models.shipped import resolve_imitator_path

    try:
        return resolve_imitator_path(str(spec), str(cfg.game.name))
    except ValueError as e:
        raise ConfigError(str(e)) from None


def check_evaluate(cfg: DictConfig) -> None:
    check_game_cfg(cfg)
    check_player_cfg(cfg)
    check_data(cfg, training=False)
    check_workers(cfg, "")
    force = check_bool(cfg, "force")
    ckpts = _get(cfg, "checkpoints")
    if not ckpts:
        raise ConfigError("checkpoints=[] is empty: give the imitators to evaluate, checkpoints=[path/a.ckpt,path/b.ckpt].")
    for p in ckpts:
        if why := not_a_file(_imitator_path(cfg, p)):
            raise ConfigError(f"checkpoints: {str(p)!r} {why}. Give existing .ckpt files (or embedded, "
                              "the imitator shipped for the game).")
    names = list(_get(cfg, "conditions") or [])
    if not names:
        raise ConfigError("conditions=[] is empty: choose from conditions=[interpolatory,extrapolatory].")
    check_driver(cfg)
    for c in names:
        if c not in _eval_conditions(cfg):
            raise ConfigError(f"conditions: {c!r} is not an evaluation condition; choose from "
                              f"{', '.join(_eval_conditions(cfg))}.")
        check_eval_condition(cfg, f"eval.{c}")
    check_eval_seeds(cfg, {c: cfg.eval[c] for c in names}, force=force, trajectories=int(cfg.data.protocol.trajectories))


def check_synthesize(cfg: DictConfig) -> None:
    check_game_cfg(cfg)
    ckpt = _get(cfg, "ckpt")
    if why := not_a_file(_imitator_path(cfg, ckpt)):
        raise ConfigError(f"ckpt={ckpt!r} is invalid: {why}. Give a combined or separate checkpoint, ckpt=<path> "
                          "(or ckpt=embedded, the imitator shipped for the game).")
    check_choice(cfg, "prior", ("empirical", "standard"))
    check_int(cfg, "samples", 1)
    check_int(cfg, "top_k", 1)
    check_int(cfg, "max_encode", 2, none_ok=True)
    check_int(cfg, "traversal_steps", 2)
    check_int(cfg, "seed", 0)
    if cfg.prior == "empirical":
        check_player_cfg(cfg)
        check_data(cfg, training=True)


def check_player_training(cfg: DictConfig) -> None:
    check_game_cfg(cfg)
    for key in ("steps", "checkpoint_every", "log_every", "eval_episodes", "ppo.n_envs", "ppo.n_steps",
                "ppo.n_epochs", "ppo.batch_size"):
        check_int(cfg, key, 1)
    check_int(cfg, "seed", 0)
    check_int(cfg, "eval_seed", 0)
    check_int(cfg, "torch_threads", 1, none_ok=True)
    check_int(cfg, "stop_at", 1, none_ok=True)
    check_choice(cfg, "precision", ("fp32", "bf16"))
    check_choice(cfg, "device", ("auto", "cpu", "cuda"))
    check_bool(cfg, "subprocess_envs")
    if cfg.get("device") == "cuda" and not cfg.evaluate_only:
        import torch

        if not torch.cuda.is_available():
            raise ConfigError("device=cuda is invalid here: no CUDA GPU is visible to torch. "
                              "Use device=auto or device=cpu.")
    stop = cfg.get("stop_at")
    if stop is not None and int(stop) % int(cfg.checkpoint_every):
        raise ConfigError(f"stop_at={stop} is invalid: it must be a multiple of checkpoint_every="
                          f"{cfg.checkpoint_every}, so the segment ends on a checkpoint to ship or resume from.")
    check_bool(cfg, "evaluate_only")
    for key in ("ppo.learning_rate", "ppo.clip_range"):
        check_float(cfg, key, 0.0, lo_open=True)
    for key in ("ppo.vf_coef", "ppo.ent_coef"):
        check_float(cfg, key, 0.0)
    check_choice(cfg, "algo", ("ppo", "qrdqn", "dqn"))
    algo = str(cfg.get("algo", "ppo"))
    if algo != "ppo":
        if str(cfg.get("precision", "fp32")) != "fp32":
            raise ConfigError(f"precision={cfg.precision} is invalid with algo={algo}: bf16 updates are for "
                              "algo=ppo only. Use precision=fp32.")
        for key in ("n_envs", "buffer_size", "batch_size", "train_freq", "gradient_steps",
                    "target_update_interval", "exploration_steps"):
            check_int(cfg, f"{algo}.{key}", 1)
        check_int(cfg, f"{algo}.learning_starts", 0)
        check_int(cfg, f"{algo}.refill_steps", 0, none_ok=True)
        check_float(cfg, f"{algo}.learning_rate", 0.0, lo_open=True)
        check_float(cfg, f"{algo}.gamma", 0.0, hi=1.0)
        check_float(cfg, f"{algo}.exploration_final_eps", 0.0, hi=1.0)
        check_bool(cfg, f"{algo}.optimize_memory_usage")
        if algo == "qrdqn":
            check_int(cfg, "qrdqn.n_quantiles", 1)
        else:
            check_float(cfg, "dqn.max_grad_norm", 0.0, lo_open=True)
    path = cfg.get("evaluate_path")
    if path is not None and (why := not_a_file(str(path))):
        raise ConfigError(f"evaluate_path={path!r} is invalid: {why}. Give a player zip.")


# --- the CLI error handler -------------------------------------------------------------------------

_DISK_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS}


def _path_setting(filename: str, cfg: DictConfig | None) -> str:
    """`` (from <key>=<value>)`` for the config setting whose path holds ``filename``, else ``""``.

    The longest matching path wins (``hydra.run.dir`` over ``paths.cache_dir`` for a run's file)."""
    if cfg is None:
        return ""
    try:
        flat = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False)
    except Exception:  # noqa: BLE001 - an unresolvable config gives no hint, never a second error
        return ""
    target = os.path.abspath(os.path.expanduser(filename))
    best = ("", "")

    def walk(node: Any, key: str) -> None:
        nonlocal best
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{key}.{k}" if key else str(k))
        elif isinstance(node, str) and node and ("/" in node or node.startswith("~")):
            root = os.path.abspath(os.path.expanduser(node))
            if (target == root or target.startswith(root.rstrip(os.sep) + os.sep)) and len(root) > len(best[1]):
                best = (key, root)

    walk(flat, "")
    if not best[0]:
        return ""
    key = "hydra.run.dir" if best[0] == "paths.output_dir" else best[0]
    return f" (from {key}={OmegaConf.select(cfg, best[0])})"


def expected_message(exc: BaseException, cfg: DictConfig | None = None) -> str | None:
    """The one-line message of an error the project expects, or None for a bug (keep its traceback).

    Expected: the project's own error classes; ValueError, TypeError, RuntimeError and
    FileNotFoundError raised by a ``raise`` in the package itself; a full disk or a folder that
    cannot be written. Hydra's instantiation wrapper is looked through.
    """
    # The project's own classes (ConfigError, DatasetError, PlayerLoadError, UnknownGameError,
    # SeedOverlapError, ...) are recognised by their module, so that this handler imports nothing heavy.
    ours = (ConfigError, FloatingPointError)
    seen = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, ours) or (type(e).__module__ or "").startswith("bc_lightning"):
            return str(e)
        if isinstance(e, OSError) and e.errno in _DISK_ERRNOS:
            what = f"{e.filename}{_path_setting(str(e.filename), cfg)}: " if e.filename else ""
            return (f"cannot write {what}{e.strerror}. Free some disk space, or point data.cache_root / "
                    "hydra.run.dir at a writable folder with room.")
        if isinstance(e, OSError) and e.filename:  # a missing, uncreatable or unusable path
            return (f"{e.filename}{_path_setting(str(e.filename), cfg)}: {e.strerror}. Give that setting a path "
                    "that exists (a file) or can be created (a folder).")
        if isinstance(e, (ValueError, TypeError, RuntimeError, FileNotFoundError)) and _raised_by_us(e):
            return str(e)
        e = e.__cause__ or (e.__context__ if not e.__suppress_context__ else None)
    return None


def _raised_by_us(e: BaseException) -> bool:
    tb = e.__traceback__
    last = None
    while tb is not None:
        last = tb
        tb = tb.tb_next
    if last is None:
        return False
    pkg = str(Path(__file__).resolve().parent)
    return str(Path(last.tb_frame.f_code.co_filename).resolve()).startswith(pkg + os.sep)


def _report(msg: str) -> None:
    lines = [ln for ln in msg.strip().splitlines() if ln.strip()] or ["(no message)"]
    more = " (set HYDRA_FULL_ERROR=1 for the details)" if len(lines) > 1 else ""
    print(f"error: {lines[0]}{more}", file=sys.stderr, flush=True)


@contextmanager
def cli_errors(cfg: DictConfig | None = None) -> Iterator[None]:
    """Around a command's body: expected errors -> one line on stderr and exit 2; Ctrl-C -> exit 130.

    Given the command's ``cfg``, a path error names the setting that gave the path.

    With ``HYDRA_FULL_ERROR=1`` every error propagates with its traceback. Unexpected errors
    (bugs) always do.
    """
    try:
        yield
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr, flush=True)
        raise SystemExit(INTERRUPT_EXIT) from None
    except Exception as e:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        msg = expected_message(e, cfg)
        if msg is None:
            raise
        _report(msg)
        raise SystemExit(USER_ERROR_EXIT) from None


def run_cli(main, config_name: str | None = None) -> None:
    """The ``if __name__ == "__main__"`` body: Ctrl-C while Hydra is still starting also exits quietly.

    It first tunes the process's allocator for training steps (:mod:`bc_lightning.malloc_tuning`).
    Given the command's ``config_name``, it first composes that config from the command line
    (:func:`bc_lightning.cli_preflight.preflight`), so that Hydra's own errors are one line too.
    """
    from bc_lightning.cli_preflight import preflight
    from bc_lightning.malloc_tuning import tune_malloc

    tune_malloc()
    if config_name is not None:
        with cli_errors():
            preflight(config_name, sys.argv[1:], Path(sys.argv[0]).stem)
    try:
        main()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr, flush=True)
        raise SystemExit(INTERRUPT_EXIT) from None
