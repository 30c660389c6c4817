"""fp16 storage of embedded players, and the check that it changes no action.

A PPO Atari player is about 1.7M float32 weights (7 MB); stored in float16 it is half that. The
loader copies the weights into the float32 network it rebuilds (``load_state_dict`` casts), so
an fp16 file computes in float32 from weights rounded once. That rounding may flip a greedy
action where two logits nearly tie, so a file is stored in fp16 only when its greedy actions
equal the float32 weights' actions on at least 10,000 observations of its own dataset (the
paper's protocol: 4:1:1 starts, sticky actions, life loss terminal).

The check is recorded in the player's card as ``fp16_check``: the trajectories played, the
observations compared, how many agreed, and the sha256 of the float32 player's selected actions.
Replaying the same trajectories with the fp16 player (:func:`protocol_actions`) must give the
same hash: trajectories follow from the actions taken, so equal hashes mean the fp16 player
selected the same action at every one of those observations.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
import io
import zipfile
from pathlib import Path

import numpy as np
import torch

from bc_lightning.data.protocol import Protocol
from bc_lightning.vector_env import make_vec_env
from bc_lightning.players.player_interface import Player
from bc_lightning.players.sb3_zip import load_weights
from bc_lightning.rollout import rollout

MIN_OBSERVATIONS = 10_000
#: Tensors with fewer weights than this are kept in float32.
KEEP_FP32_BELOW = 65_536


def rewrite_policy(src: Path, dst: Path, transform: Callable[[dict], dict]) -> None:
    """Copy the SB3 zip ``src`` to ``dst`` without its optimizer state, with ``policy.pth``'s state
    dict replaced by ``transform(state)`` (the one copier of player zips: fp16, no target network)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename == "policy.optimizer.pth":
                continue
            blob = zin.read(item.filename)
            if item.filename == "policy.pth":
                buf = io.BytesIO()
                torch.save(transform(load_weights(blob, "policy.pth", Path(src))), buf)
                blob = buf.getvalue()
            zout.writestr(item, blob)


def halve_weights(src: Path, dst: Path) -> int:
    """Copy the SB3 zip ``src`` to ``dst`` with its float32 weights stored as float16 (but for
    tensors under :data:`KEEP_FP32_BELOW` weights) and without its optimizer state. Returns the
    number of tensors converted."""
    # PPO's shared extractor appears under three prefixes with one storage; keep them shared, or
    # the file would hold three copies.
    halves: dict[tuple[int, int], torch.Tensor] = {}

    def halve(state: dict) -> dict:
        half = {}
        for k, v in state.items():
            # Small tensors (biases, the action and value heads) stay float32: they are nothing
            # to the size, and rounding them is where near-ties flip most easily.
            if v.dtype == torch.float32 and v.numel() >= KEEP_FP32_BELOW:
                key = (v.untyped_storage().data_ptr(), v.storage_offset())
                if key not in halves:
                    halves[key] = v.half()
                v = halves[key]
            half[k] = v
        return half

    rewrite_policy(src, dst, halve)
    return len(halves)


def weights_dtype(path: Path) -> str:
    """``float16`` or ``float32``: the dtype that holds most of the floating weights of an SB3
    zip's policy (an fp16 file keeps its small tensors in float32)."""
    with zipfile.ZipFile(path) as zf:
        state = load_weights(zf.read("policy.pth"), "policy.pth", Path(path))
    by: dict[str, int] = {}
    for v in state.values():
        if v.is_floating_point():
            d = str(v.dtype).removeprefix("torch.")
            by[d] = by.get(d, 0) + v.numel()
    return max(by, key=by.get)


def protocol_actions(
    player: Player, game: str, *, trajectories: int | None = None, min_observations: int = MIN_OBSERVATIONS,
    observer: Player | None = None, n_envs: int = 16,
) -> tuple[np.ndarray, np.ndarray | None, int]:
    """The player's own dataset under the paper's protocol (seed 0), as its selected actions.

    Plays the protocol's trajectories 0, 1, 2, ... in rounds of ``n_envs`` until they hold at least
    ``min_observations`` steps, then keeps the shortest prefix that does (or exactly
    ``trajectories`` of them, when given). Returns the selected actions int64 (N,) in trajectory
    order, the ``observer``'s greedy actions on the same observations int64 (N,) (or None), and
    the number of trajectories.
    """
    protocol = Protocol()
    episodes: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}

    def keep(ep) -> None:
        a = ep.arrays()
        episodes[ep.spec.index] = (a["selected"], a.get("observer"))

    observers = {"observer": lambda obs, keys: observer.act(obs)} if observer is not None else None
    env = make_vec_env(game, n_envs, protocol.rules)
    try:
        played = 0
        while True:
            want = trajectories if trajectories is not None else played + n_envs
            if want > played:
                rollout(env, player, protocol.specs(want)[played:], keep, observers=observers, keep_frames=False)
                played = want
            lengths = np.cumsum([len(episodes[i][0]) for i in range(played)])
            if trajectories is not None:
                n = trajectories
                break
            if lengths[-1] >= min_observations:
                n = int(np.searchsorted(lengths, min_observations) + 1)
                break
    finally:
        env.close()
    selected = np.concatenate([episodes[i][0] for i in range(n)])
    seen = np.concatenate([episodes[i][1] for i in range(n)]) if observer is not None else None
    return selected, seen, n


def actions_sha256(actions: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(actions, dtype=np.int64).tobytes()).hexdigest()


def fp16_check(fp32_player: Player, fp16_player: Player, game: str) -> dict:
    """Drive the protocol's trajectories with the float32 player, the fp16 one observing; the
    card's ``fp16_check`` record. ``agreeing == observations`` is required to ship fp16."""
    selected, seen, n = protocol_actions(fp32_player, game, observer=fp16_player)
    return {
        "trajectories": n,
        "protocol": "paper (seed 0, 4:1:1 starts, sticky p = 0.25, life loss terminal)",
        "observations": int(len(selected)),
        "agreeing": int((selected == seen).sum()),
        "fp32_selected_sha256": actions_sha256(selected),
    }
