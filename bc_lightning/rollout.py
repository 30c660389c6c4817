"""The lockstep rollout loop shared by data generation and Algorithm-1 evaluation.

Many slots of a :class:`~bc_lightning.envs.LockstepEnv` play episodes side by side. At every
step the player is called once on the whole batch of observations (one forward pass), and so is
every observer (for evaluation: each imitator). When a slot's episode ends, the next pending
episode starts in it, so the batch stays full until the queue runs dry.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from bc_lightning.envs import LockstepEnv
from bc_lightning.players.player_interface import Player, PolicyStep, act_policy

log = logging.getLogger(__name__)

#: An observer maps the batch of observations uint8 (n_envs, 4, 84, 84) and the slots' keys
#: int64 (n_envs, 2) to actions int64 (n_envs,), or to (actions, log-probabilities float32
#: (n_envs, A)) where it has a distribution (an imitator). A key is (episode seed, step within
#: the episode) for an active slot and (-1, -1) for an idle one, so that an observer that needs
#: randomness can derive it from the episode and step alone, never from the batch layout.
Observer = Callable[[np.ndarray, np.ndarray], "np.ndarray | tuple[np.ndarray, np.ndarray]"]


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode to play: its index in the dataset or evaluation, its seed, and its random start."""

    index: int
    seed: int
    random_actions: int


@dataclass
class Episode:
    """What one slot recorded. Per-step arrays have length L (the recorded steps).

    ``prefix``: uint8 (3, 84, 84), the three frames before the first recorded one (zeros after a
    reset, or the last frames of the random phase). ``frames``: uint8 (L, 84, 84), the newest frame
    of each observation the player acted on, so the stack at step t is
    ``concat(prefix, frames)[t : t + 4]``. ``selected``/``taken``: int64; ``repeated``: bool;
    ``reward``: float32 raw; ``lives``: int16; ``extras[name]``: int64 per observer.
    ``policy``/``network``: float32 (A,) per step, the distribution the selected action was drawn
    from and the player network's softmax, recorded for a player that samples only (empty for a
    greedy one). ``extra_logp[name]``: float32 (A,) per step, an observer's log-probabilities.
    """

    spec: EpisodeSpec
    prefix: np.ndarray
    frames: list[np.ndarray] = field(default_factory=list)
    selected: list[int] = field(default_factory=list)
    taken: list[int] = field(default_factory=list)
    repeated: list[bool] = field(default_factory=list)
    reward: list[float] = field(default_factory=list)
    lives: list[int] = field(default_factory=list)
    extras: dict[str, list[int]] = field(default_factory=dict)
    policy: list[np.ndarray] = field(default_factory=list)
    network: list[np.ndarray] = field(default_factory=list)
    extra_logp: dict[str, list[np.ndarray]] = field(default_factory=dict)
    truncated: bool = False

    def __len__(self) -> int:
        return len(self.selected)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {
            "selected": np.asarray(self.selected, np.int64),
            "taken": np.asarray(self.taken, np.int64),
            "repeated": np.asarray(self.repeated, bool),
            "reward": np.asarray(self.reward, np.float32),
            "lives": np.asarray(self.lives, np.int16),
        }
        for k, v in self.extras.items():
            out[k] = np.asarray(v, np.int64)
        return out

    def policy_array(self) -> np.ndarray | None:
        """float32 (L, 2, A): per step the distribution drawn from, then the network's softmax;
        ``None`` for a greedy player's episode."""
        if not self.policy:
            return None
        return np.stack([np.stack(self.policy), np.stack(self.network)], axis=1).astype(np.float32)


def _record_decision(ep: Episode, i: int, obs: np.ndarray | None, decision: PolicyStep, extra: dict) -> None:
    """Append slot ``i``'s step to its episode: the newest frame (unless ``obs`` is None), the
    player's choice and distribution, and each observer's action and log-probabilities."""
    if obs is not None:
        ep.frames.append(obs[i, -1].copy())
    ep.selected.append(int(decision.actions[i]))
    if decision.policy is not None:
        ep.policy.append(decision.policy[i])
        ep.network.append(decision.network[i])
    for k, v in extra.items():
        if isinstance(v, tuple):
            v, logp = v
            ep.extra_logp.setdefault(k, []).append(logp[i])
        ep.extras[k].append(int(v[i]))


class _Lane:
    """One lockstep env's slots within a rollout: their episodes, the episodes begun but not yet
    active (an env may play a start over several steps, the C++ env), and a step in flight."""

    def __init__(self, env: LockstepEnv, observers: dict[str, Observer], keep_frames: bool) -> None:
        self.env = env
        self.observers = observers
        self.keep_frames = keep_frames
        self.episodes: list[Episode | None] = [None] * env.n_envs
        self.pending: dict[int, EpisodeSpec] = {}
        self.sent: np.ndarray | None = None  # the slots active when the step in flight was sent
        self._result = None  # a step's result, for an env that steps at once (no send / recv)
        self._split = hasattr(env, "send") and hasattr(env, "recv")

    def busy(self) -> bool:
        return bool(self.env.active.any()) or bool(self.pending) or self.sent is not None

    def start(self, slots, queue: list[EpisodeSpec]) -> None:
        """Begin the next pending episodes in ``slots`` (the env picks which), then open those
        that are active. Begin them all before reading any observation, so that worker processes
        play their random phases side by side."""
        for slot in slots:
            if not queue:
                break
            spec = queue.pop(self.env.choose(int(slot), queue))
            self.pending[int(slot)] = spec
            self.env.begin(int(slot), spec.seed, spec.random_actions)
        self.env.wait()
        self.open_started()

    def open_started(self) -> None:
        for slot in [s for s in self.pending if self.env.active[s]]:
            spec = self.pending.pop(slot)
            self.episodes[slot] = Episode(spec=spec, prefix=self.env.obs[slot, :3].copy(),
                                          extras={k: [] for k in self.observers})

    def send(self, player: Player) -> None:
        """Decide for every active slot (one batched call per player and observer) and start the step."""
        env = self.env
        obs = env.obs
        active = np.flatnonzero(env.active)
        selected = np.zeros(env.n_envs, np.int64)
        if len(active):
            keys = np.full((env.n_envs, 2), -1, np.int64)
            for i in active:
                keys[i] = (self.episodes[i].spec.seed, len(self.episodes[i].selected))
            # Inactive slots hold stale observations; the batch keeps its size so that a slot's
            # result never depends on how many neighbours are still playing.
            decision = act_policy(player, obs, keys)
            selected[:] = decision.actions
            extra = {k: f(obs, keys) for k, f in self.observers.items()}
            for i in active:
                _record_decision(self.episodes[i], i, obs if self.keep_frames else None, decision, extra)
        if self._split:
            env.send(selected)
        else:
            self._result = env.step(selected)
        self.sent = active

    def recv(self, on_end: Callable[[Episode], None], queue: list[EpisodeSpec]) -> int:
        """Finish the step in flight: record it, hand over the episodes that ended and start the
        next ones in their slots. Returns the steps recorded."""
        res = self.env.recv() if self._split else self._result
        active, self.sent, self._result = self.sent, None, None
        ended = []
        for i in active:
            ep = self.episodes[i]
            ep.taken.append(int(res.taken[i]))
            ep.repeated.append(bool(res.repeated[i]))
            ep.reward.append(float(res.reward[i]))
            ep.lives.append(int(res.lives[i]))
            if res.done[i]:
                ep.truncated = bool(res.truncated[i])
                self.episodes[i] = None
                on_end(ep)
                ended.append(int(i))
        self.open_started()
        if ended and queue:
            self.start(ended, queue)
        return len(active)


def rollout(
    env: LockstepEnv,
    player: Player,
    specs: Sequence[EpisodeSpec],
    on_end: Callable[[Episode], None],
    *,
    observers: dict[str, Observer] | None = None,
    keep_frames: bool = True,
) -> int:
    """Play every spec to its end; call ``on_end`` with each finished :class:`Episode`.

    Returns the number of agent steps recorded. Episodes end in any order; each depends on its
    own spec only, so the result per episode does not depend on how the queue was scheduled.

    An env with ``lanes`` (:class:`~bc_lightning.envs_ale_vector.LanedAtariVecEnv`) has its slots
    in groups that step on their own: while one lane's games are emulated (its ``send``), the
    player decides for the next one, so the emulator threads and the player overlap.
    """
    observers = observers or {}
    queue = list(specs)[::-1]
    lanes = [_Lane(e, observers, keep_frames) for e in getattr(env, "lanes", [env])]
    for lane in lanes:
        lane.start(range(lane.env.n_envs), queue)
    steps = 0
    while any(lane.busy() for lane in lanes):
        for lane in lanes:
            if lane.sent is not None:
                steps += lane.recv(on_end, queue)
            if lane.env.active.any() or lane.pending:
                lane.send(player)
    return steps
