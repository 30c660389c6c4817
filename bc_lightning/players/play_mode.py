"""How a player turns its network's scores into an action: greedy, sampled at a temperature, or ε-greedy.

A :class:`PlayMode` is part of the player's identity: a player that samples generates another
dataset than the same weights played greedily. Its randomness comes from (episode seed, step)
alone (:func:`draw_actions`), never from a global RNG, the slot or the batch, so a sampling
player's dataset is the same bytes with 1 or 16 envs and 0 or 2 workers.
"""

from __future__ import annotations

import hashlib
import zlib
from dataclasses import dataclass

import numpy as np
import torch

MODES = ("greedy", "sample", "epsilon")
#: The ε of ``player.policy=epsilon`` when ``player.epsilon`` is not given: the usual ε of DQN's
#: Atari evaluation (Mnih et al. 2015).
DEFAULT_EPSILON = 0.05
# Salt of the players' draws, so they are independent of the VAE imitators' noise on the same keys.
_DRAW_TAG = zlib.crc32(b"player-policy")


@dataclass(frozen=True)
class PlayMode:
    """``player.policy``, ``player.temperature`` and ``player.epsilon``.

    ``sample``: softmax(scores / T), which is a PPO/A2C player's own categorical distribution at
    T = 1, and Boltzmann over Q for a DQN, QR-DQN or SB2 DQN. ``epsilon``: with probability ε a
    uniformly random action, else the greedy one (π = (1 - ε)·onehot(argmax) + ε / A).
    """

    policy: str = "greedy"
    temperature: float = 1.0
    epsilon: float = 0.0

    def __post_init__(self) -> None:
        if self.policy not in MODES:
            raise ValueError(f"player.policy={self.policy!r} is not a play mode: give one of {', '.join(MODES)}.")
        if not (self.temperature > 0 and np.isfinite(self.temperature)):
            raise ValueError(f"player.temperature={self.temperature!r} must be a positive number (1: the player's "
                             "own distribution; below 1 nearer greedy, above 1 more random).")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"player.epsilon={self.epsilon!r} must lie in [0, 1] (e.g. player.epsilon=0.05).")

    @classmethod
    def from_args(cls, policy: str | None = "greedy", temperature: float | None = None,
                  epsilon: float | None = None) -> PlayMode:
        """The mode of the player config's three keys; a parameter the mode does not use is refused."""
        policy = policy or "greedy"
        if temperature is not None and policy != "sample":
            raise ValueError(f"player.temperature={temperature} only applies to player.policy=sample "
                             f"(here player.policy={policy}): drop it, or set player.policy=sample.")
        if epsilon is not None and policy != "epsilon":
            raise ValueError(f"player.epsilon={epsilon} only applies to player.policy=epsilon "
                             f"(here player.policy={policy}): drop it, or set player.policy=epsilon.")
        if policy == "sample":
            return cls("sample", temperature=float(1.0 if temperature is None else temperature))
        if policy == "epsilon":
            return cls("epsilon", epsilon=float(DEFAULT_EPSILON if epsilon is None else epsilon))
        return cls(policy)

    @property
    def greedy(self) -> bool:
        return self.policy == "greedy"

    def tag(self) -> str:
        """A short label of the mode: ``""`` (greedy), ``sample-T1``, ``epsilon-0.05``."""
        if self.policy == "sample":
            return f"sample-T{self.temperature:g}"
        if self.policy == "epsilon":
            return f"epsilon-{self.epsilon:g}"
        return ""

    def record(self) -> dict:
        """What a manifest and a results.json say about the mode (written only when not greedy)."""
        out: dict = {"policy": self.policy}
        if self.policy == "sample":
            out["temperature"] = self.temperature
        if self.policy == "epsilon":
            out["epsilon"] = self.epsilon
        return out

    def identity(self, base: str) -> str:
        """The player's identity in this mode: ``base`` itself when greedy (every existing dataset
        keeps its name), else 16 hex digits of ``base`` and the mode."""
        if self.greedy:
            return base
        return hashlib.sha256(f"{base}|{self.tag()}".encode()).hexdigest()[:16]

    def distribution(self, scores: torch.Tensor, kind: str) -> torch.Tensor:
        """The distribution the action is drawn from, float32 (N, A), from scores float32 (N, A).

        ``kind``: ``"logits"`` (an actor's) or ``"q"`` (action values). The greedy action is the
        one the player's greedy forward pass picks: argmax of the probabilities for an actor, as
        SB3's ``CategoricalDistribution.mode()``, argmax of Q otherwise.
        """
        if self.policy == "sample":
            return torch.softmax(scores.double() / self.temperature, dim=1).float()
        greedy = network_probs(scores, kind).argmax(dim=1) if kind == "logits" else scores.argmax(dim=1)
        onehot = torch.nn.functional.one_hot(greedy, scores.shape[1]).float()
        if self.policy == "epsilon":
            return (1.0 - self.epsilon) * onehot + self.epsilon / scores.shape[1]
        return onehot


def network_probs(scores: torch.Tensor, kind: str) -> torch.Tensor:
    """The network's own softmax, float32 (N, A): an actor's categorical probabilities, softmax(Q)
    for a value network."""
    if kind == "logits":
        return torch.distributions.Categorical(logits=scores, validate_args=False).probs
    return torch.softmax(scores, dim=1)


def draw_actions(pi: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """One action per row drawn from ``pi`` float32 (N, A), int64 (N,).

    Row i draws one uniform number from (episode seed, step) = ``keys[i]`` (and a fixed salt) and
    inverts the cumulative distribution, in float64. Idle rows (key -1) get the mode of ``pi``.
    """
    actions = pi.argmax(axis=1).astype(np.int64)
    cdf = np.cumsum(pi.astype(np.float64), axis=1)
    for i, (seed, step) in enumerate(keys.tolist()):
        if seed >= 0:
            u = np.random.default_rng([seed, step, _DRAW_TAG]).random() * cdf[i, -1]
            # The first action whose cumulative mass exceeds u: never one of zero probability.
            actions[i] = min(int(np.searchsorted(cdf[i], u, side="right")), pi.shape[1] - 1)
    return actions
