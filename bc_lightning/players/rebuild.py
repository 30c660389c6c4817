"""Rebuild an SB3 policy network from its state dict's keys and shapes (no SB3 code, no pickle).

Covered layouts (SB3 1.0 to 2.x, sb3-contrib):

* DQN ``QNetwork``: ``q_net.features_extractor.*`` + ``q_net.q_net.{0,2,..}``; the target copy
  ``q_net_target.*`` is ignored.
* QR-DQN ``QuantileNetwork``: ``quantile_net.*`` likewise, output n_quantiles x n_actions.
* PPO / A2C ``ActorCriticPolicy``: ``features_extractor.*`` or ``pi_features_extractor.*``,
  ``mlp_extractor.shared_net`` (SB3 1.x) and ``mlp_extractor.policy_net``, ``action_net``; the
  critic (``value_net``, ``mlp_extractor.value_net``, ``vf_features_extractor``) is ignored,
  whether its features extractor is shared or separate.

A features extractor is SB3's ``NatureCNN`` (``cnn.0/2/4``, ``linear.0``) or ``FlattenExtractor``
(no weights). Anything else is refused before any step is played, naming the keys.
"""

from __future__ import annotations

import math
import re

import torch
from torch import nn

from bc_lightning.players.player_interface import PlayerLoadError
from bc_lightning.players.networks import NATURE_STRIDES, NatureCNN, SB3Greedy, mlp
from bc_lightning.players.sb3_zip import TRUST_HINT, SB3Zip

ACTIVATIONS: dict[str, type[nn.Module]] = {
    n: getattr(nn, n) for n in ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "SELU", "Mish")
}
KNOWN_EXTRACTORS = ("NatureCNN", "FlattenExtractor")


class _Keys:
    """The state dict, handing out sub-dicts by prefix and remembering what was recognised."""

    def __init__(self, state: dict[str, torch.Tensor]) -> None:
        self.state = state
        self.used: set[str] = set()

    def take(self, prefix: str) -> dict[str, torch.Tensor]:
        sub = {k[len(prefix):]: v for k, v in self.state.items() if k.startswith(prefix)}
        self.used |= {prefix + k for k in sub}
        return sub

    def has(self, prefix: str) -> bool:
        return any(k.startswith(prefix) for k in self.state)

    def unused(self) -> list[str]:
        return sorted(set(self.state) - self.used)


def _refuse(path, what: str, keys: list[str] | None = None) -> PlayerLoadError:
    listed = f" Unrecognised keys: {', '.join(keys[:12])}{' ...' if len(keys) > 12 else ''}." if keys else ""
    return PlayerLoadError(f"Player file {path}: {what}.{listed} {TRUST_HINT[0].upper()}{TRUST_HINT[1:]}.")


def _linear_stack(sub: dict[str, torch.Tensor], prefix: str, path) -> list[tuple[int, int]]:
    """Sizes (in, out) of an SB3 Sequential of Linear layers at indices 0, 2, 4, ..."""
    idx = sorted({int(m.group(1)) for k in sub if (m := re.fullmatch(r"(\d+)\.(weight|bias)", k))})
    expected = {f"{i}.{p}" for i in idx for p in ("weight", "bias")}
    if set(sub) != expected or idx != list(range(0, 2 * len(idx), 2)):
        raise _refuse(path, f"'{prefix}' is not a stack of Linear layers", sorted(prefix + k for k in set(sub) - expected)
                      or sorted(prefix + k for k in sub))
    sizes = []
    for i in idx:
        w, b = sub[f"{i}.weight"], sub[f"{i}.bias"]
        if w.ndim != 2 or b.shape != (w.shape[0],):
            raise _refuse(path, f"'{prefix}{i}' has shapes {tuple(w.shape)} / {tuple(b.shape)}, not a Linear layer")
        sizes.append((int(w.shape[1]), int(w.shape[0])))
    for (_, out), (n_in, _) in zip(sizes, sizes[1:]):
        if out != n_in:
            raise _refuse(path, f"'{prefix}' layers do not chain ({sizes})")
    return sizes


def _extractor(sub: dict[str, torch.Tensor], prefix: str, obs_shape: tuple[int, ...], path) -> tuple[nn.Module, int]:
    """The features extractor for ``sub`` and its output size."""
    if not sub:
        return nn.Flatten(), math.prod(obs_shape)
    names = {f"cnn.{i}.{p}" for i in (0, 2, 4) for p in ("weight", "bias")} | {"linear.0.weight", "linear.0.bias"}
    if set(sub) != names:
        raise _refuse(path, f"features extractor '{prefix}' is neither NatureCNN nor FlattenExtractor",
                      sorted(prefix + k for k in set(sub) - names) or sorted(prefix + k for k in sub))
    convs = []
    for i in (0, 2, 4):
        w = sub[f"cnn.{i}.weight"]
        if w.ndim != 4 or w.shape[2] != w.shape[3] or int(w.shape[2]) not in NATURE_STRIDES:
            raise _refuse(path, f"'{prefix}cnn.{i}.weight' has shape {tuple(w.shape)}, not a Nature-CNN convolution")
        convs.append((int(w.shape[1]), int(w.shape[0]), int(w.shape[2])))
    if len(obs_shape) != 3 or convs[0][0] != obs_shape[0]:
        raise _refuse(path, f"its CNN takes {convs[0][0]} channels but the observation space is {obs_shape}")
    h, w_ = obs_shape[1:]
    for _, _, k in convs:
        h, w_ = (h - k) // NATURE_STRIDES[k] + 1, (w_ - k) // NATURE_STRIDES[k] + 1
    lin = sub["linear.0.weight"]
    n_flatten = convs[-1][1] * h * w_
    if lin.ndim != 2 or lin.shape[1] != n_flatten:
        raise _refuse(path, f"'{prefix}linear.0.weight' has shape {tuple(lin.shape)}; the CNN gives {n_flatten} features")
    net = NatureCNN(convs, n_flatten, int(lin.shape[0]))
    net.load_state_dict(sub, strict=True)
    return net, int(lin.shape[0])


def _activation(kwargs: dict, default: type[nn.Module], path) -> type[nn.Module]:
    text = kwargs.get("activation_fn")
    if text is None:
        return default
    m = re.fullmatch(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>", str(text))
    if not m or m.group(1) not in ACTIVATIONS:
        raise _refuse(path, f"policy_kwargs activation_fn {text!r} is not one of torch's {', '.join(ACTIVATIONS)}")
    return ACTIVATIONS[m.group(1)]


def _load_seq(seq: nn.Sequential, sub: dict[str, torch.Tensor]) -> None:
    seq.load_state_dict(sub, strict=True)


def rebuild_sb3(z: SB3Zip) -> tuple[SB3Greedy, str]:
    """The greedy network of an SB3 zip, and its algorithm name (dqn, qrdqn, ppo, a2c)."""
    path, obs, act = z.path, z.observation_space, z.action_space
    if act.kind != "Discrete" or act.n is None or act.start != 0:
        raise PlayerLoadError(f"Player file {path} has action space {act.kind}{act.shape} (start {act.start}); "
                              "a player needs Discrete actions from 0.")
    if obs.kind != "Box":
        raise _refuse(path, f"its observation space is {obs.kind or 'unknown'}; only Box observations are supported")
    kwargs = z.policy_kwargs
    for key in ("features_extractor_class",):
        cls = kwargs.get(key)
        if cls is not None and not any(f".{name}'" in str(cls) for name in KNOWN_EXTRACTORS):
            raise _refuse(path, f"policy_kwargs {key} is {cls}, not one of {', '.join(KNOWN_EXTRACTORS)}")
    normalize = obs.is_image() and bool(kwargs.get("normalize_images", True))
    keys = _Keys(z.state_dict)
    n = int(act.n)
    if keys.has("q_net.") or keys.has("quantile_net."):
        features, head, kind, algo, expect_module = _value_head(keys, kwargs, obs, n, path)
    elif keys.has("action_net."):
        features, head, kind, algo, expect_module = _actor_head(keys, kwargs, obs, n, path, z.data)
    else:
        raise _refuse(path, "its policy.pth is not a DQN, QR-DQN or actor-critic policy", keys.unused())
    if keys.unused():
        raise _refuse(path, f"its {algo} policy has weights this loader does not know", keys.unused())
    module = z.policy_module
    if module and f".{expect_module}." not in f".{module}.":
        raise _refuse(path, f"policy_class module {module!r} does not match its weights ({algo})")
    net = SB3Greedy(kind, features, head, normalize, n).eval()
    return net, algo


def _value_head(keys: _Keys, kwargs: dict, obs, n: int, path) -> tuple:
    """A DQN's or QR-DQN's features and Q (or quantile) head: (features, head, kind, algo, module)."""
    quantile = keys.has("quantile_net.")
    name = "quantile_net" if quantile else "q_net"
    features, dim = _extractor(keys.take(f"{name}.features_extractor."), f"{name}.features_extractor.", obs.shape, path)
    sub = keys.take(f"{name}.{name}.")
    sizes = _linear_stack(sub, f"{name}.{name}.", path)
    keys.take(f"{name}_target.")  # the target network plays no part in acting
    head = mlp(sizes, _activation(kwargs, nn.ReLU, path), last_activation=False)
    out = sizes[-1][1] if sizes else 0
    if not sizes or sizes[0][0] != dim or out % n or (not quantile and out != n):
        raise _refuse(path, f"'{name}.{name}' maps {sizes[0][0] if sizes else '?'} -> {out}, but the features are {dim} "
                            f"and the game has {n} actions")
    if quantile and kwargs.get("n_quantiles") not in (None, out // n):
        raise _refuse(path, f"{out} quantile outputs do not fit n_quantiles={kwargs['n_quantiles']} x {n} actions")
    _load_seq(head, sub)
    return (features, head, "quantile", "qrdqn", "qrdqn") if quantile else (features, head, "q", "dqn", "dqn")


def _actor_head(keys: _Keys, kwargs: dict, obs, n: int, path, data: dict) -> tuple:
    """A PPO's or A2C's actor: its features, latent nets and action net (the critic is dropped)."""
    pi_prefix = "pi_features_extractor." if keys.has("pi_features_extractor.") else "features_extractor."
    features, dim = _extractor(keys.take(pi_prefix), pi_prefix, obs.shape, path)
    for critic in ("features_extractor.", "vf_features_extractor.", "mlp_extractor.value_net.", "value_net."):
        keys.take(critic)  # the critic plays no part in acting
    act_fn = _activation(kwargs, nn.Tanh, path)
    parts: list[nn.Module] = []
    last = dim
    for part in ("mlp_extractor.shared_net.", "mlp_extractor.policy_net."):
        sub = keys.take(part)
        sizes = _linear_stack(sub, part, path) if sub else []
        if sizes and sizes[0][0] != last:
            raise _refuse(path, f"'{part}' takes {sizes[0][0]} inputs but receives {last}")
        seq = mlp(sizes, act_fn, last_activation=True)
        _load_seq(seq, sub)
        parts.append(seq)
        last = sizes[-1][1] if sizes else last
    an = keys.take("action_net.")
    if set(an) != {"weight", "bias"} or tuple(an["weight"].shape) != (n, last):
        raise _refuse(path, f"'action_net' has shapes {[tuple(v.shape) for v in an.values()]}, expected ({n}, {last})")
    action_net = nn.Linear(last, n)
    action_net.load_state_dict(an, strict=True)
    algo = "ppo" if "clip_range" in data else "a2c" if "n_steps" in data else "actor-critic"
    return features, nn.Sequential(*parts, action_net), "actor", algo, "common"
