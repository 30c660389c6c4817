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
PROTOCOL = {
    "trajectories": 300,
    "conditions": [[0, 4], [75, 1], [100, 1]],
    "sticky_p": 0.25,
    "terminal_on_life_loss": True,
    "val_fraction": 0.2,
    "epochs": 20,
    "interpolatory_episodes": 300,
    "extrapolatory_episodes": 300,
}


def protocol_deviations(cfg, *, training: bool = True, evaluation: bool = True) -> list[str]:
    """Every way ``cfg`` departs from the paper's protocol, as short human-readable phrases.

    ``cfg`` is a composed train or evaluate config (``data``, ``eval`` and, for training,
    ``epochs``). An empty list means the full protocol. Written into ``results.json`` as
    ``label`` so a reduced run can never pass for a full one in Table III.
    """
    out: list[str] = []
    data = cfg.get("data") or {}
    proto = data.get("protocol") or {}
    p = PROTOCOL

    def differs(name: str, ours, paper, fmt=str) -> None:
        if ours is not None and ours != paper:
            out.append(f"{name} {fmt(ours)} (paper {fmt(paper)})")

    differs("trajectories", proto.get("trajectories"), p["trajectories"])
    conds = proto.get("conditions")
    differs("start mix", [list(c) for c in conds] if conds is not None else None, p["conditions"])
    differs("sticky p", proto.get("sticky_p"), p["sticky_p"])
    differs("terminal on life loss", proto.get("terminal_on_life_loss"), p["terminal_on_life_loss"])
    if proto.get("max_steps") is not None and int(proto["max_steps"]) < 27000:
        out.append(f"trajectories capped at {proto['max_steps']} steps")
    differs("validation fraction", (data.get("split") or {}).get("val_fraction"), p["val_fraction"])
    if data.get("train_trajectories") is not None:
        out.append(f"{data['train_trajectories']} training trajectories (paper: all of the 80% split)")
    if training:
        differs("epochs", cfg.get("epochs"), p["epochs"])
    if evaluation:
        for c in ("interpolatory", "extrapolatory"):
            ev = (cfg.get("eval") or {}).get(c) or {}
            differs(f"{c} episodes", ev.get("episodes"), p[f"{c}_episodes"])
    return out
