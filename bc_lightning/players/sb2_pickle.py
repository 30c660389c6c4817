"""Stable-Baselines 2 (TensorFlow) RL Zoo DQN ``.pkl`` files, read without running their code.

The file is one pickle of ``(data, params)``. A restricted unpickler resolves only numpy's
array-reconstruction globals; every other class reference (``gym.spaces.Box``, the policy class,
a payload's ``os.system``) becomes an inert stub that records its arguments and state and can do
nothing else, so no foreign module is imported and no foreign code runs.

``params`` is a list of arrays in TensorFlow graph-variable order, without names: a leading
scalar (the exploration epsilon), the online network, then the target network (same shapes).
The online network of SB2's dueling ``deepq`` policy is, per stream, its dense layers
(kernel (in, out), bias, and with layer norm beta then gamma): the action stream then the state
stream. The CNN policy starts with the Nature CNN (HWIO kernels) in the action stream's scope,
and its two heads come straight from the 512 features. The layout is identified from the shapes;
anything else is refused.
"""

from __future__ import annotations

import io
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from bc_lightning.players.player_interface import PlayerLoadError
from bc_lightning.players.networks import NATURE_STRIDES, SB2DuelingDQN, SB2NatureCNN, sb2_hidden

PICKLE_MAGIC = (b"\x80\x02", b"\x80\x03", b"\x80\x04", b"\x80\x05")


def _numpy_globals() -> dict[tuple[str, str], object]:
    try:
        from numpy._core import multiarray  # numpy >= 2
    except ImportError:  # pragma: no cover - numpy 1.x
        from numpy.core import multiarray
    allowed: dict[tuple[str, str], object] = {("numpy", "ndarray"): np.ndarray, ("numpy", "dtype"): np.dtype}
    for mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
        allowed[(mod, "_reconstruct")] = multiarray._reconstruct
        allowed[(mod, "scalar")] = multiarray.scalar
    return allowed


class Stub:
    """An inert stand-in for a class or function the pickle names. Calling it builds another stub."""

    ref = "?"

    def __new__(cls, *args, **kwargs):
        obj = object.__new__(cls)
        obj.__dict__["args"], obj.__dict__["state"] = args, None
        return obj

    def __init__(self, *args, **kwargs) -> None:
        pass

    def __setstate__(self, state) -> None:
        self.__dict__["state"] = state

    def __repr__(self) -> str:
        return f"<stub {self.ref}>"


class RestrictedUnpickler(pickle.Unpickler):
    """Resolves numpy array reconstruction only; any other global is a fresh :class:`Stub` class."""

    _allowed = _numpy_globals()

    def find_class(self, module: str, name: str):
        if (module, name) in self._allowed:
            return self._allowed[(module, name)]
        return type(name, (Stub,), {"ref": f"{module}.{name}", "__module__": "bc_lightning.stub"})

    def persistent_load(self, pid):
        raise pickle.UnpicklingError("persistent ids are not supported")


def restricted_load(blob: bytes):
    """Unpickle ``blob`` with :class:`RestrictedUnpickler`."""
    return RestrictedUnpickler(io.BytesIO(blob)).load()


def stub_ref(obj) -> str:
    """``module.name`` of a stub class or of a stub built from one (directly or via copyreg)."""
    if isinstance(obj, type) and issubclass(obj, Stub):
        return obj.ref
    if isinstance(obj, Stub):
        if obj.ref in ("copyreg._reconstructor", "copy_reg._reconstructor") and obj.args:
            return stub_ref(obj.args[0])
        return obj.ref
    return type(obj).__name__


def stub_state(obj) -> dict:
    """The state dict a stub received (BUILD), or {}."""
    return obj.state if isinstance(obj, Stub) and isinstance(obj.state, dict) else {}


@dataclass
class SB2Dqn:
    """A loaded SB2 DQN: the torch network and its spaces."""

    net: SB2DuelingDQN
    obs_shape: tuple[int, ...]
    obs_dtype: str
    n_actions: int
    policy: str  # the policy class as the file names it, e.g. utils.CustomDQNPolicy
    layout: str  # "mlp[64]+layernorm", "nature-cnn", ...


def is_pickle(path: str | Path) -> bool:
    with open(path, "rb") as f:
        return f.read(2) in PICKLE_MAGIC


def _dense(w: np.ndarray, b: np.ndarray) -> nn.Linear:
    lin = nn.Linear(w.shape[0], w.shape[1])
    with torch.no_grad():
        lin.weight.copy_(torch.from_numpy(np.ascontiguousarray(w.T)))
        lin.bias.copy_(torch.from_numpy(b))
    return lin


def _blocks(arrays: list[np.ndarray], path) -> list[tuple[str, list[np.ndarray]]]:
    """Group one network's arrays into ("conv", [k, b]), ("dense", [w, b]) and ("dense_ln", [w, b, beta, gamma])."""
    out, i = [], 0
    while i < len(arrays):
        w = arrays[i]
        b = arrays[i + 1] if i + 1 < len(arrays) else None
        if b is None or b.ndim != 1 or w.ndim not in (2, 4) or b.shape[0] != w.shape[-1]:
            raise PlayerLoadError(f"Player file {path}: SB2 parameter {i} has shape {w.shape} followed by "
                                  f"{None if b is None else b.shape}; not a dense or conv layer of SB2's DQN.")
        if w.ndim == 4:
            out.append(("conv", [w, b]))
            i += 2
            continue
        nxt = arrays[i + 2:i + 4]
        if len(nxt) == 2 and all(a.shape == (w.shape[1],) for a in nxt):
            out.append(("dense_ln", [w, b, *nxt]))
            i += 4
        else:
            out.append(("dense", [w, b]))
            i += 2
    return out


def _hidden(blocks, path) -> tuple[nn.Sequential, bool]:
    sizes = [(int(p[0].shape[0]), int(p[0].shape[1])) for _, p in blocks]
    kinds = {k for k, _ in blocks}
    if len(kinds) > 1:
        raise PlayerLoadError(f"Player file {path}: SB2 hidden layers mix layer norm and none; not SB2's DQN layout.")
    ln = kinds == {"dense_ln"}
    seq = sb2_hidden(sizes, ln)
    linears = [m for m in seq if isinstance(m, nn.Linear)]
    norms = [m for m in seq if not isinstance(m, (nn.Linear, nn.ReLU))]
    for j, (_, p) in enumerate(blocks):
        with torch.no_grad():
            linears[j].weight.copy_(torch.from_numpy(np.ascontiguousarray(p[0].T)))
            linears[j].bias.copy_(torch.from_numpy(p[1]))
            if ln:
                norms[j].beta.copy_(torch.from_numpy(p[2]))
                norms[j].gamma.copy_(torch.from_numpy(p[3]))
    return seq, ln


def build_sb2_dqn(params: list[np.ndarray], obs_shape: tuple[int, ...], n_actions: int, path) -> tuple[SB2DuelingDQN, str]:
    """The torch dueling DQN for SB2's ``params`` list (online net, then target copy)."""
    arrays = [np.asarray(p, dtype=np.float32) for p in params]
    body = [a for a in arrays if a.ndim > 0]
    if len(arrays) - len(body) > 1 or any(a.ndim == 0 for a in arrays[len(arrays) - len(body):]):
        raise PlayerLoadError(f"Player file {path}: SB2 parameters have scalars beside the leading one; not SB2's DQN.")
    half = len(body) // 2
    if len(body) % 2 or [a.shape for a in body[:half]] != [a.shape for a in body[half:]]:
        raise PlayerLoadError(
            f"Player file {path}: its {len(body)} SB2 parameter arrays are not one network and its target copy "
            f"(shapes {[a.shape for a in body]}); not a plain SB2 DQN (parameter noise and others are not supported)."
        )
    blocks = _blocks(body[:half], path)
    convs = [p for k, p in blocks if k == "conv"]
    dense = [(k, p) for k, p in blocks if k != "conv"]
    shapes = [tuple(p[0].shape) for _, p in blocks]
    bad = PlayerLoadError(
        f"Player file {path}: SB2 layer shapes {shapes} are not SB2's dueling DQN (MLP or Nature CNN) for "
        f"observations {obs_shape} and {n_actions} actions."
    )
    if convs:
        # Nature CNN (3 convs, dense 512) in the action stream, then the A head and the V head.
        if [kind for kind, _ in blocks] != ["conv"] * 3 + ["dense"] * 3 or len(obs_shape) != 3:
            raise bad
        spec = []
        for k_, _b in convs:
            kh, kw, c_in, c_out = k_.shape
            if kh != kw or kh not in NATURE_STRIDES:
                raise bad
            spec.append((int(c_in), int(c_out), int(kh)))
        h, w = obs_shape[0], obs_shape[1]
        for _, _, k in spec:
            h, w = (h - k) // NATURE_STRIDES[k] + 1, (w - k) // NATURE_STRIDES[k] + 1
        (fc_w, fc_b), (a_w, a_b), (v_w, v_b) = (p for _, p in dense)
        if spec[0][0] != obs_shape[2] or fc_w.shape[0] != spec[-1][1] * h * w or a_w.shape != (fc_w.shape[1], n_actions) \
                or v_w.shape != (fc_w.shape[1], 1):
            raise bad
        cnn = SB2NatureCNN(spec, int(fc_w.shape[0]), int(fc_w.shape[1]))
        with torch.no_grad():
            for conv, (k_, b_) in zip(cnn.convs, convs):
                conv.weight.copy_(torch.from_numpy(np.ascontiguousarray(k_.transpose(3, 2, 0, 1))))  # HWIO -> OIHW
                conv.bias.copy_(torch.from_numpy(b_))
            cnn.fc.weight.copy_(torch.from_numpy(np.ascontiguousarray(fc_w.T)))
            cnn.fc.bias.copy_(torch.from_numpy(fc_b))
        net = SB2DuelingDQN(cnn, nn.Identity(), _dense(a_w, a_b), nn.Identity(), _dense(v_w, v_b))
        return net.eval(), "nature-cnn"
    # MLP: [hidden..., A out] then [hidden..., V out], both streams from the flattened observation.
    k = len(dense) // 2 - 1
    if len(dense) % 2 or k < 0 or dense[k][1][0].shape[1] != n_actions or dense[-1][1][0].shape[1] != 1 \
            or len(dense[k][1]) != 2 or len(dense[-1][1]) != 2:
        raise bad
    a_blocks, v_blocks = dense[:k], dense[k + 1:-1]
    if [p[0].shape for _, p in a_blocks] != [p[0].shape for _, p in v_blocks]:
        raise bad
    first_in = (a_blocks[0][1][0] if a_blocks else dense[k][1][0]).shape[0]
    if first_in != int(np.prod(obs_shape)):
        raise bad
    a_hidden, ln = _hidden(a_blocks, path) if a_blocks else (nn.Sequential(), False)
    v_hidden, _ = _hidden(v_blocks, path) if v_blocks else (nn.Sequential(), False)
    net = SB2DuelingDQN(None, a_hidden, _dense(*dense[k][1]), v_hidden, _dense(*dense[-1][1]))
    layers = [int(p[0].shape[1]) for _, p in a_blocks]
    return net.eval(), f"mlp{layers}{'+layernorm' if ln else ''}"


def load_sb2_dqn(path: str | Path) -> SB2Dqn:
    """Load an SB2 zoo DQN ``.pkl`` safely; raises PlayerLoadError naming the file."""
    path = Path(path)
    try:
        obj = restricted_load(path.read_bytes())
    except Exception as e:  # noqa: BLE001 - any malformed pickle
        raise PlayerLoadError(f"Player file {path} is not a readable SB2 pickle ({type(e).__name__}: {e}).") from None
    if not (isinstance(obj, tuple) and len(obj) == 2 and isinstance(obj[0], dict) and isinstance(obj[1], list)):
        raise PlayerLoadError(f"Player file {path} is a pickle but not SB2's (data, params) pair.")
    data, params = obj
    if not all(isinstance(p, (np.ndarray, np.generic)) and p.dtype.kind == "f" for p in params):
        raise PlayerLoadError(f"Player file {path}: SB2 params are not all float arrays.")
    obs, act = data.get("observation_space"), data.get("action_space")
    if not stub_ref(obs).endswith("spaces.box.Box") or not stub_ref(act).endswith("spaces.discrete.Discrete"):
        raise PlayerLoadError(f"Player file {path}: SB2 spaces are {stub_ref(obs)} / {stub_ref(act)}; "
                              "a player needs a Box observation and Discrete actions.")
    o, a = stub_state(obs), stub_state(act)
    try:
        obs_shape = tuple(int(s) for s in o["shape"])
        n_actions = int(a["n"])
        dtype = str(np.dtype(o["dtype"])) if isinstance(o.get("dtype"), np.dtype) else str(o.get("dtype"))
    except (KeyError, TypeError, ValueError):
        raise PlayerLoadError(f"Player file {path}: SB2 spaces lack shape / n.") from None
    if data.get("param_noise"):
        raise PlayerLoadError(f"Player file {path}: an SB2 DQN trained with parameter noise; its layout is not supported.")
    net, layout = build_sb2_dqn(params, obs_shape, n_actions, path)
    return SB2Dqn(net=net, obs_shape=obs_shape, obs_dtype=dtype, n_actions=n_actions,
                  policy=stub_ref(data.get("policy")), layout=layout)
