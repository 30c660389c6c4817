"""Read an SB3 model zip without unpickling anything: ``data`` as JSON, ``policy.pth`` as weights.

SB3 writes ``data`` as JSON in which every object that is not plain JSON is a cloudpickle
(``:serialized:``) with, beside it, its plain attributes (or their ``str``). Only those plain
fields are read here: the spaces' shape, dtype, bounds and ``n``; ``policy_class``'s
``__module__``; and the plain entries of ``policy_kwargs``. This holds for files saved by SB3 1.0
(``gym`` spaces, Python 3.7) to 2.x (``gymnasium`` spaces), with or without ``gym`` installed.
"""

from __future__ import annotations

import io
import json
import pickle
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import torch

from bc_lightning.players.player_interface import PlayerLoadError

TRUST_HINT = "if you trust this file, player.trust_pickle=true loads it with SB3's own (pickle) loader"


@dataclass
class SpaceInfo:
    """The plain facts of an observation or action space."""

    kind: str  # "Box", "Discrete", or the class name given
    shape: tuple[int, ...] = ()
    dtype: str = ""
    n: int | None = None
    start: int = 0  # Discrete(start=...): actions start there (gymnasium)
    low: str | None = None  # numpy repr, possibly elided with "..."
    high: str | None = None

    def is_image(self) -> bool:
        """SB3's ``is_image_space``: uint8 Box of rank 3 with bounds 0 and 255."""
        if self.kind != "Box" or self.dtype != "uint8" or len(self.shape) != 3:
            return False
        return _only(self.low, "0") and _only(self.high, "255")


@dataclass
class SB3Zip:
    """The plain content of an SB3 zip."""

    path: Path
    data: dict  # the JSON, with ``:serialized:`` entries left as base64 text (never decoded)
    state_dict: dict[str, torch.Tensor]
    sb3_version: str
    observation_space: SpaceInfo
    action_space: SpaceInfo
    policy_module: str
    policy_kwargs: dict = field(default_factory=dict)
    has_optimizer: bool = False


def _only(text: str | None, value: str) -> bool:
    """Whether a numpy repr of bounds holds only ``value`` (None: unknown, taken as SB3 Atari's)."""
    if text is None:
        return True
    tokens = set(re.findall(r"[-+0-9.eE]+|inf|nan", text)) - {"..."}
    return bool(tokens) and all(t.rstrip(".") == value for t in tokens)


def _space(entry, what: str, path: Path) -> SpaceInfo:
    if not isinstance(entry, dict):
        raise PlayerLoadError(f"Player file {path}: its {what} is not recorded in the data JSON; {TRUST_HINT}.")
    kind = re.sub(r".*\.", "", str(entry.get(":type:", "")).strip("<>'\" ").removeprefix("class '"))
    shape = entry.get("_shape", entry.get("shape"))
    try:
        n = int(entry["n"]) if "n" in entry else None
        start = int(entry.get("start") or 0)
        shape = tuple(int(s) for s in shape) if shape is not None else ()
    except (TypeError, ValueError):
        raise PlayerLoadError(f"Player file {path}: its {what} has unreadable plain fields; {TRUST_HINT}.") from None
    return SpaceInfo(kind=kind, shape=shape, dtype=str(entry.get("dtype", "")), n=n, start=start,
                     low=entry.get("low") if isinstance(entry.get("low"), str) else None,
                     high=entry.get("high") if isinstance(entry.get("high"), str) else None)


def plain_policy_kwargs(entry) -> dict:
    """``policy_kwargs`` without its pickle: JSON values as they are, classes as their ``str``."""
    if not isinstance(entry, dict):
        return {}
    return {k: v for k, v in entry.items() if not k.startswith(":")}


def load_weights(blob: bytes, what: str, path: Path) -> dict:
    """``torch.load(weights_only=True)`` of a zip member; a file that carries code is refused."""
    try:
        return torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        first = str(e).strip().splitlines()[-1][:200] if str(e).strip() else type(e).__name__
        raise PlayerLoadError(
            f"Player file {path}: {what} is not plain weights (loading it would run code: {first}). Refused."
        ) from None
    except Exception as e:  # noqa: BLE001 - corrupt member
        raise PlayerLoadError(f"Player file {path}: {what} is corrupt ({type(e).__name__}: {e}).") from None


def _not_a_player_zip(path: Path, names: list[str]) -> str:
    """Why a zip is no SB3 model, in one short line: what it is instead, and what to pass."""
    if any(n.endswith("/data.pkl") for n in names):  # torch.save's zip layout: <name>/data.pkl, <name>/data/0...
        return (f"Player file {path} is a PyTorch checkpoint (an imitator's .ckpt?), not a player. Give "
                "player.path=<an SB3 agent .zip or SB2 zoo .pkl>; an imitator checkpoint goes to ckpt=... or "
                "checkpoints=[...].")
    shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
    return (f"Player file {path} is not an SB3 model zip: it lacks 'data' or 'policy.pth' (it holds {shown}). "
            "Give player.path=<an SB3 agent .zip or SB2 zoo .pkl>.")


def read_sb3_zip(path: str | Path) -> SB3Zip:
    """Open ``path`` and return its plain content; raises PlayerLoadError naming the file."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            names = zf.namelist()
            if bad is not None:
                raise PlayerLoadError(f"Player file {path} is corrupt: member {bad} fails its CRC check.")
            if "data" not in names or "policy.pth" not in names:
                raise PlayerLoadError(_not_a_player_zip(path, names))
            raw_data = zf.read("data")
            policy = zf.read("policy.pth")
            version = zf.read("_stable_baselines3_version").decode(errors="replace").strip() \
                if "_stable_baselines3_version" in names else "?"
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise PlayerLoadError(f"Player file {path} is corrupt: {e}") from e
    try:
        data = json.loads(raw_data)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise PlayerLoadError(f"Player file {path}: its 'data' is not JSON ({e}).") from None
    if not isinstance(data, dict):
        raise PlayerLoadError(f"Player file {path}: its 'data' is not a JSON object.")
    state = load_weights(policy, "policy.pth", path)
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise PlayerLoadError(f"Player file {path}: policy.pth is not a state dict of tensors.")
    pc = data.get("policy_class")
    return SB3Zip(
        path=path,
        data=data,
        state_dict=state,
        sb3_version=version,
        observation_space=_space(data.get("observation_space"), "observation space", path),
        action_space=_space(data.get("action_space"), "action space", path),
        policy_module=str(pc.get("__module__", "")) if isinstance(pc, dict) else "",
        policy_kwargs=plain_policy_kwargs(data.get("policy_kwargs")),
        has_optimizer="policy.optimizer.pth" in names,
    )


def read_member_weights(path: str | Path, member: str) -> dict:
    """Another weights member of the zip (e.g. ``policy.optimizer.pth``), with weights_only=True."""
    path = Path(path)
    with zipfile.ZipFile(path) as zf:
        return load_weights(zf.read(member), member, path)

