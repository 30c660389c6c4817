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
