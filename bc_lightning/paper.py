"""The paper's reported numbers (SPEC sections 3-4), to print beside ours."""

from __future__ import annotations

from pathlib import Path

from bc_lightning.data.targets import Targets
from bc_lightning.env_rules import PAPER_RULES
from bc_lightning.model_names import model_name_of

#: Table III: game -> model -> (interpolatory %, extrapolatory %).
TABLE3: dict[str, dict[str, tuple[float, float]]] = {
    "BeamRider": {"combined": (76.4, 72.0), "cnn": (77.9, 73.8), "separate": (53.0, 47.4)},
    "Breakout": {"combined": (85.8, 77.8), "cnn": (85.9, 80.1), "separate": (54.3, 38.1)},
    "Enduro": {"combined": (88.2, 88.5), "cnn": (88.3, 88.7), "separate": (67.1, 67.8)},
    "MsPacman": {"combined": (80.3, 72.6), "cnn": (80.5, 71.0), "separate": (59.0, 58.3)},
    "Pong": {"combined": (88.2, 87.5), "cnn": (91.6, 90.9), "separate": (37.2, 36.7)},
    "Qbert": {"combined": (89.9, 61.0), "cnn": (90.9, 58.1), "separate": (53.0, 37.3)},
    "Seaquest": {"combined": (64.2, 53.2), "cnn": (67.7, 58.3), "separate": (34.8, 24.0)},
    "SpaceInvaders": {"combined": (71.0, 45.9), "cnn": (73.4, 45.1), "separate": (57.2, 39.1)},
}

#: Table I: game -> (train stacks, validation stacks).
TABLE1: dict[str, tuple[int, int]] = {
    "BeamRider": (163_583, 40_768),
    "Breakout": (33_973, 8_954),
    "Enduro": (816_334, 207_382),
    "MsPacman": (93_344, 21_402),
    "Pong": (581_119, 149_462),
    "Qbert": (60_438, 15_120),
    "Seaquest": (134_142, 35_456),
    "SpaceInvaders": (95_489, 20_448),
}

#: The paper's protocol (SPEC sections 1-5), what :func:`protocol_deviations` compares against.
#: Kept apart from conf/'s defaults on purpose: a changed default must still show as a deviation.
PROTOCOL = {
    "trajectories": 300,
    "conditions": [[0, 4], [75, 1], [100, 1]],
    **PAPER_RULES.as_dict(),  # sticky_p 0.25, terminal_on_life_loss, max_steps 27,000
    "val_fraction": 0.2,
    "epochs": 20,
    "batch_size": 32,
    "precision": "fp32",
    "player": "SB2 zoo v1.4 DQN",
    "eval": {
        "interpolatory": {"episodes": 300, "conditions": [[0, 4], [75, 1], [100, 1]]},
        "extrapolatory": {"episodes": 300, "conditions": [[150, 1]]},
    },
}

#: Table II: model -> hyperparameter -> the paper's value (the Separate VAE's stages train
#: ``epochs`` each); ``(game, model)`` entries override them.
HPARAMS: dict = {
    "combined": {"lr": 1e-3, "l2": 1e-2, "alpha": 1000.0, "latent_dim": 32},
    "cnn": {"lr": 1e-3, "l2": 1e-4},
    "separate": {"vae_lr": 1e-4, "vae_l2": 1e-6, "pred_lr": 1e-2, "pred_l2": 1e-6, "latent_dim": 32,
                 "vae_epochs": 20, "predictor_epochs": 20},
    ("Pong", "cnn"): {"lr": 1e-4, "l2": 1e-8},
}

_NAMES = {"trajectories": "trajectories", "episodes": "episodes", "conditions": "start mix",
          "sticky_p": "sticky p", "terminal_on_life_loss": "terminal on life loss",
          "lr": "learning rate", "l2": "L2 weight λ", "alpha": "α", "latent_dim": "latent size",
          "vae_lr": "VAE learning rate", "vae_l2": "VAE L2 weight λ", "pred_lr": "predictor learning rate",
          "pred_l2": "predictor L2 weight λ", "vae_epochs": "VAE epochs", "predictor_epochs": "predictor epochs"}

#: Precision values that are the paper's fp32.
_FP32 = ("32-true", "32", 32)
#: Player loaders (``player._target_``) -> what they give, for the label.
_PLAYER_KINDS = {"load_embedded": "embedded", "load_hub": "SB3 zoo DQN", "load_file": "file"}


def _protocol_differences(prefix: str, ours, paper: dict, unit: str) -> list[str]:
    """Differences of one protocol block (the data's, or one evaluation condition's) from ``paper``."""
    out = []
    for key, want in paper.items():
        value = ours.get(key)
        if key == "conditions" and value is not None:
            value = [list(c) for c in value]
        if value is not None and value != want:
            out.append(f"{prefix}{_NAMES[key]} {value} (paper {want})")
    if ours.get("max_steps") is not None and int(ours["max_steps"]) < PROTOCOL["max_steps"]:
        out.append(f"{prefix}capped at {ours['max_steps']} steps per {unit}")
    return out


def _training_differences(cfg) -> list[str]:
    """Epochs, batch limits, debug mode, batch size, precision and the model's Table II values."""
    out = []
    if cfg.get("budget_name"):
        out.append(f"budget={cfg.get('budget_name')}")
    if cfg.get("debug_mode"):
        out.append(f"debug={cfg.get('debug_mode')}")
    if cfg.get("epochs") is not None and cfg.get("epochs") != PROTOCOL["epochs"]:
        out.append(f"epochs {cfg.get('epochs')} (paper {PROTOCOL['epochs']})")
    trainer = cfg.get("trainer") or {}
    model = model_name_of(cfg)
    max_epochs = trainer.get("max_epochs")
    if (max_epochs is not None and max_epochs != cfg.get("epochs") and model != "separate"
            and max_epochs != PROTOCOL["epochs"]):
        out.append(f"trainer.max_epochs {max_epochs} (paper {PROTOCOL['epochs']})")
    if trainer.get("fast_dev_run"):
        out.append("fast_dev_run (one batch)")
    for key in ("limit_train_batches", "limit_val_batches"):
        v = trainer.get(key)
        if v is not None and v != 1.0:
            out.append(f"{key} {v} (paper: all batches)")
    precision = trainer.get("precision")
    if precision is not None and precision not in _FP32:
        out.append(f"precision {precision} (paper {PROTOCOL['precision']})")
    if Targets.of((cfg.get("data") or {}).get("targets")) is not Targets.selected:
        out.append("trained on the player's recorded action distribution, a distillation "
                   "(data.targets=distribution; paper: the selected actions)")
    batch = (cfg.get("data") or {}).get("batch_size")
    if batch is not None and batch != PROTOCOL["batch_size"]:
        out.append(f"batch size {batch} (paper {PROTOCOL['batch_size']})")
    if model is not None:
        game = (cfg.get("game") or {}).get("name")
        paper = HPARAMS[model] | HPARAMS.get((game, model), {})
        for key, want in paper.items():
            value = cfg.model.get(key)
            if key.endswith("epochs"):
                want = cfg.get("epochs", want)  # a changed ``epochs`` is named once, above
            if value is not None and value != want:
                out.append(f"{_NAMES[key]} {value} (paper {want:g})")
    return out


def player_phrase(name: str, failing: str | None = None, source: str | None = None) -> str:
    """The label phrase naming a player that is not the paper's: ``player <name>[, shipped below its
    skill test: <why>] (paper: <the paper's player>[; <source>])``. ``source`` says who named it
    when not the run itself (the report, for labels that predate naming the player)."""
    below = f", shipped below its skill test: {failing}" if failing else ""
    return f"player {name}{below} (paper: {PROTOCOL['player']}{f'; {source}' if source else ''})"


def join_label(parts) -> str | None:
    """A ``results.json`` label: its departures joined by ``; ``, or None when there are none."""
    return "; ".join(parts) or None


def label_parts(label: str | None) -> list[str]:
    """The departures of a label made by :func:`join_label`, in order. A ``; `` inside parentheses
    belongs to its part (a :func:`player_phrase` can hold one), so this is the one parser of labels."""
    parts, depth, cur = [], 0, ""
    for ch in label or "":
        depth += (ch == "(") - (ch == ")")
        if ch == ";" and depth == 0:
            parts.append(cur.strip())
            cur = ""
        else:
            cur += ch
    return [p for p in parts + [cur.strip()] if p]


def names_player(label: str | None) -> bool:
    """Whether a ``results.json`` label holds a :func:`player_phrase`."""
    return any(part.startswith("player ") for part in label_parts(label))


def player_deviation(cfg, player=None) -> str | None:
    """The player, when it is not the paper's (the SB2 zoo v1.4 DQN per game, further trained).

    A player object that sets ``paper_player = True`` is the paper's; no player this project
    can load is, so every label names the player.
    """
    # Imported here, not at the top: the players package imports torch, and report reads this module only for its tables.
    from bc_lightning.players.player_interface import skill_test_failure

    if player is not None and getattr(player, "paper_player", False):
        return None
    pcfg = cfg.get("player") or {}
    target = str(pcfg.get("_target_", "")).rsplit(".", 1)[-1]
    kind = _PLAYER_KINDS.get(target, target or "unknown")
    name = getattr(player, "name", None) or (Path(str(pcfg["path"])).name if pcfg.get("path") else None)
    return player_phrase(name or kind, skill_test_failure(player))  # no failure for no player object


def recorded_deviations(cfg, source: dict, player: dict) -> list[str]:
    """The label of a run on play recorded elsewhere: where the data came from, that the paper's
    protocol did not make it, the training departures, and that offline agreement scores it."""
    what = source.get("format", "recorded")
    where = source.get("id") or ", ".join(map(str, (source.get("trials") or [])[:3])) or "?"
    return [f"recorded play ({what} {where}, player {player.get('name', '?')}): not the paper's protocol, "
            "player or starts", *_training_differences(cfg),
            "scored by offline agreement on held-out recorded episodes, not Algorithm 1 (no live player)"]


def protocol_deviations(cfg, *, training: bool = True, evaluation: bool = True, player=None,
                        conditions=None) -> list[str]:
    """Every way ``cfg`` departs from the paper's protocol, as short human-readable phrases.

    ``cfg`` is a composed train or evaluate config (``data``, ``eval``, ``player`` and, for
    training, ``epochs``, ``trainer`` and ``model``). ``player``: the loaded player, if any.
    ``conditions``: name -> evaluation condition config actually played (default: ``cfg.eval``).
    An empty list means the full protocol. Written into ``results.json`` as ``label`` so a
    reduced run can never pass for a full one in Table III.
    """
    data = cfg.get("data") or {}
    shared = {k: PROTOCOL[k] for k in ("sticky_p", "terminal_on_life_loss")}
    out = _protocol_differences("", data.get("protocol") or {},
                                {k: PROTOCOL[k] for k in ("trajectories", "conditions")} | shared, "trajectory")
    val_fraction = (data.get("split") or {}).get("val_fraction")
    if val_fraction is not None and val_fraction != PROTOCOL["val_fraction"]:
        out.append(f"validation fraction {val_fraction} (paper {PROTOCOL['val_fraction']})")
    if data.get("train_trajectories") is not None:
        out.append(f"{data['train_trajectories']} training trajectories (paper: all of the 80% split)")
    if training:
        out += _training_differences(cfg)
    if evaluation:
        conds = conditions if conditions is not None else (cfg.get("eval") or {})
        if ((cfg.get("eval") or {}).get("driver") or "player") != "player":
            out.append("the imitator drives, the player observes (eval.driver=imitator)")
        for c, paper in PROTOCOL["eval"].items():
            if c not in conds:
                out.append(f"{c} not evaluated")
                continue
            out += _protocol_differences(f"{c} ", conds[c] or {}, paper | shared, "episode")
    p = player_deviation(cfg, player)
    if p:
        out.append(p)
    play = getattr(player, "play", None)
    if play is not None and not play.greedy:
        how = (f"samples its actions at temperature {play.temperature:g}" if play.policy == "sample"
               else f"acts epsilon-greedy with epsilon {play.epsilon:g}")
        out.append(f"the player {how} (player.policy={play.policy}; paper: greedy)")
    return out
