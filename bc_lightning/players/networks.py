"""Torch networks of the players we load, rebuilt from weights alone (no player code is run).

Each network maps a batch of observations in the layout of the player's observation space to
its greedy actions, int64 (N,), with exactly the operations of the library that trained it, so
the actions are the same bit for bit:

* :class:`SB3Greedy`: stable-baselines3 DQN ``QNetwork`` (argmax Q), sb3-contrib QR-DQN
  (argmax of the mean over quantiles) and PPO/A2C ``ActorCriticPolicy`` (the mode of the
  categorical distribution, i.e. argmax of its probabilities), each with a Nature-CNN or a
  flatten features extractor.
* :class:`SB2DuelingDQN`: Stable-Baselines 2's (TensorFlow) dueling DQN, Q = V + (A - mean A),
  with its MLP (optional layer norm) or its Nature CNN (input / 255, NHWC flatten order).
"""

from __future__ import annotations

import torch
from torch import nn

# Nature-CNN kernel size -> stride; the strides are not in the weights, the kernels identify them.
NATURE_STRIDES = {8: 4, 4: 2, 3: 1}


class NatureCNN(nn.Module):
    """SB3's ``NatureCNN`` with the same module names (``cnn.0/2/4``, ``linear.0``).

    Input float (N, C, 84, 84), already scaled; output float (N, features_dim).
    """

    def __init__(self, convs: list[tuple[int, int, int]], n_flatten: int, features_dim: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for c_in, c_out, k in convs:
            layers += [nn.Conv2d(c_in, c_out, kernel_size=k, stride=NATURE_STRIDES[k], padding=0), nn.ReLU()]
        self.cnn = nn.Sequential(*layers, nn.Flatten())
        self.linear = nn.Sequential(nn.Linear(n_flatten, features_dim), nn.ReLU())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.linear(self.cnn(x))


def mlp(sizes: list[tuple[int, int]], activation: type[nn.Module], last_activation: bool) -> nn.Sequential:
    """SB3's ``create_mlp`` / ``MlpExtractor`` layout: Linear, activation, ... (indices 0, 2, 4, ...).

    ``last_activation`` is False for a Q-network's output layer, True for a policy latent net.
    """
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(sizes):
        layers.append(nn.Linear(n_in, n_out))
        if last_activation or i < len(sizes) - 1:
            layers.append(activation())
    return nn.Sequential(*layers)


class SB3Greedy(nn.Module):
    """A greedy SB3 policy: features extractor, then a Q, quantile or actor head.

    Args:
        kind: ``"q"`` (DQN), ``"quantile"`` (QR-DQN) or ``"actor"`` (PPO, A2C).
        features: ``NatureCNN`` or ``nn.Flatten``.
        head: the Sequential after the features: Q-values (N, A), quantiles (N, Q*A), or, for an
            actor, the latent nets then ``action_net`` producing logits (N, A).
        normalize: divide by 255 (SB3's ``preprocess_obs`` for an image space with
            ``normalize_images``).
        n_actions: A.
    """

    def __init__(self, kind: str, features: nn.Module, head: nn.Module, normalize: bool, n_actions: int) -> None:
        super().__init__()
        self.kind, self.normalize, self.n_actions = kind, normalize, n_actions
        self.features, self.head = features, head

    @property
    def score_kind(self) -> str:
        """What :meth:`scores` gives: ``"logits"`` (an actor) or ``"q"`` (DQN's Q, QR-DQN's mean quantile)."""
        return "logits" if self.kind == "actor" else "q"

    @torch.no_grad()
    def scores(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (N, *obs_shape), any dtype -> float32 (N, A): logits, Q, or the mean over quantiles."""
        x = obs.float()
        if self.normalize:
            x = x / 255.0
        out = self.head(self.features(x))
        if self.kind == "quantile":
            # sb3-contrib QuantileNetwork: view(-1, n_quantiles, n_actions), mean over quantiles.
            return out.view(-1, out.shape[1] // self.n_actions, self.n_actions).mean(dim=1)
        return out

    @torch.no_grad()
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (N, *obs_shape), any dtype -> int64 (N,)."""
        out = self.scores(obs)
        if self.kind in ("q", "quantile"):
            return out.argmax(dim=1).reshape(-1)
        # SB3 CategoricalDistribution.mode(): argmax of the normalised probabilities (not of the
        # raw logits), so near-ties resolve exactly as SB3 resolves them. The arguments' checks are
        # skipped (they change no value), as they cost more than the head's arithmetic.
        return torch.distributions.Categorical(logits=out, validate_args=False).probs.argmax(dim=1)


class SB2LayerNorm(nn.Module):
    """``tf.contrib.layers.layer_norm`` over the last axis: variance epsilon 1e-12, beta then gamma."""

    def __init__(self, size: int) -> None:
        super().__init__()
        self.beta = nn.Parameter(torch.zeros(size))
        self.gamma = nn.Parameter(torch.ones(size))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        mean = x.mean(dim=-1, keepdim=True)
        var = ((x - mean) ** 2).mean(dim=-1, keepdim=True)
        return (x - mean) * torch.rsqrt(var + 1e-12) * self.gamma + self.beta


class SB2NatureCNN(nn.Module):
    """SB2's ``nature_cnn`` on NHWC input float (N, 84, 84, C) in [0, 1]; output (N, 512).

    Convolutions are VALID with ReLU; the conv output is flattened in TensorFlow's NHWC order so
    the first dense layer's TensorFlow weights apply unchanged (after a transpose).
    """

    def __init__(self, convs: list[tuple[int, int, int]], n_flatten: int, features_dim: int) -> None:
        super().__init__()
        self.convs = nn.ModuleList(nn.Conv2d(c_in, c_out, k, stride=NATURE_STRIDES[k]) for c_in, c_out, k in convs)
        self.fc = nn.Linear(n_flatten, features_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.permute(0, 3, 1, 2)
        for conv in self.convs:
            x = torch.relu(conv(x))
        x = x.permute(0, 2, 3, 1).flatten(1)  # NHWC flatten, as tf.layers.flatten
        return torch.relu(self.fc(x))


class SB2DuelingDQN(nn.Module):
    """SB2 ``deepq`` FeedForwardPolicy with ``dueling=True``: Q = V + (A - mean_a A); greedy argmax Q.

    MLP: both streams start from the flattened observation, each with its own hidden layers
    (``fully_connected`` -> optional layer norm -> ReLU). CNN: one Nature CNN (input / 255) and the
    two heads straight from its 512 features.
    """

    def __init__(self, cnn: SB2NatureCNN | None, a_hidden: nn.Module, a_out: nn.Linear, v_hidden: nn.Module,
                 v_out: nn.Linear) -> None:
        super().__init__()
        self.cnn = cnn
        self.a_hidden, self.a_out, self.v_hidden, self.v_out = a_hidden, a_out, v_hidden, v_out

    def q_values(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (N, *obs_shape) -> Q float32 (N, A)."""
        x = obs.float()
        if self.cnn is not None:
            x = self.cnn(x / 255.0)
        else:
            x = x.flatten(1)
        a = self.a_out(self.a_hidden(x))
        v = self.v_out(self.v_hidden(x))
        return v + (a - a.mean(dim=1, keepdim=True))

    score_kind = "q"

    @torch.no_grad()
    def scores(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (N, *obs_shape) -> Q float32 (N, A), without gradients."""
        return self.q_values(obs)

    @torch.no_grad()
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.q_values(obs).argmax(dim=1)


def sb2_hidden(sizes: list[tuple[int, int]], layer_norm: bool) -> nn.Sequential:
    """SB2's MLP hidden stack: for each layer Linear, (layer norm), ReLU."""
    layers: list[nn.Module] = []
    for n_in, n_out in sizes:
        layers.append(nn.Linear(n_in, n_out))
        if layer_norm:
            layers.append(SB2LayerNorm(n_out))
        layers.append(nn.ReLU())
    return nn.Sequential(*layers)
