"""The paper's reported numbers (SPEC sections 3-4), to print beside ours."""

from __future__ import annotations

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

#: The paper's protocol (SPEC sections 1, 3-5), what :func:`protocol_deviations` compares against.
#: Kept apart from conf/'s defaults on purpose: a changed default must still show as a deviation.
PROTOCOL = {
    "trajectories": 300,
    "conditions": [[0, 4], [75, 1], [100, 1]],
    "sticky_p": 0.25,
    "terminal_on_life_loss": True,
    "max_steps": 27_000,
    "val_fraction": 0.2,
    "epochs": 20,
    "eval": {
        "interpolatory": {"episodes": 300, "conditions": [[0, 4], [75, 1], [100, 1]]},
        "extrapolatory": {"episodes": 300, "conditions": [[150, 1]]},
    },
}


_NAMES = {"trajectories": "trajectories", "episodes": "episodes", "conditions": "start mix",
          "sticky_p": "sticky p", "terminal_on_life_loss": "terminal on life loss"}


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


def protocol_deviations(cfg, *, training: bool = True, evaluation: bool = True) -> list[str]:
    """Every way ``cfg`` departs from the paper's protocol, as short human-readable phrases.

    ``cfg`` is a composed train or evaluate config (``data``, ``eval`` and, for training,
    ``epochs``). An empty list means the full protocol. Written into ``results.json`` as
    ``label`` so a reduced run can never pass for a full one in Table III.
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
    if training and cfg.get("epochs") is not None and cfg.get("epochs") != PROTOCOL["epochs"]:
        out.append(f"epochs {cfg.get('epochs')} (paper {PROTOCOL['epochs']})")
    if evaluation:
        if ((cfg.get("eval") or {}).get("driver") or "player") != "player":
            out.append("the imitator drives, the player observes (eval.driver=imitator)")
        for c, paper in PROTOCOL["eval"].items():
            out += _protocol_differences(f"{c} ", (cfg.get("eval") or {}).get(c) or {}, paper | shared, "episode")
    return out
