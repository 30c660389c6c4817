"""The one Atari environment factory.

Everything that plays a game (data generation, Algorithm-1 evaluation, player training and
player scoring) builds its environments here:

* :func:`make_env` builds one preprocessed game with exactly SB3's ``AtariWrapper`` defaults
  (no-op reset, frame skip 4 with a max over the last two RGB frames, FIRE on reset, 84x84
  grayscale with ``INTER_AREA``, optional terminal on life loss). Rewards come out raw; the sign
  clip is applied by the caller so that both are kept.
* :func:`make_sb3_vec_env` wraps N of those in an SB3 ``VecEnv`` + ``VecFrameStack(4)``, for PPO
  training and full-game scoring.
* :class:`AtariVecEnv` runs N of those in lockstep with our own agent-step protocol: random
  initial actions, sticky actions on the *taken* action, a (4, 84, 84) uint8 frame stack with the
  newest frame last and zeros after a reset, and one trajectory per episode.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import partial
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import ale_py
import gymnasium as gym
import numpy as np
from stable_baselines3.common.atari_wrappers import AtariWrapper, EpisodicLifeEnv, WarpFrame
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecFrameStack,
)

from bc_lightning.env_rules import PAPER_RULES, EnvRules, sticky_action
from bc_lightning.games import env_id, n_actions

log = logging.getLogger(__name__)

gym.register_envs(ale_py)
# ale-py prints its version banner for every emulator it starts; errors still print.
ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)

FRAME_SHAPE = (84, 84)
STACK = 4

#: Games whose emulation does not depend on the ALE's own RNG seed or on what the previous game
#: left in RAM (with sticky actions off in ALE, as here). For them a new trajectory re-seeds only
#: the env's numpy RNG (the no-op count) instead of reloading the ROM, which costs about a quarter
#: second. The result is bit-identical to a full seeded reset, and to SB3: tests/test_envs.py
#: plays at least 10 trajectories to their natural ends in one slot for every game listed and
#: compares them with fresh slots and with SB3. Not listed, so always fully reset: BeamRider (its
#: frames depend on the ALE seed) and Seaquest (its soft reset keeps some RAM bytes of the
#: previous game, so a reused slot left SB3's trajectories after three or four of them).
FAST_RESEED_GAMES = frozenset({"Breakout", "Enduro", "MsPacman", "Pong", "Qbert", "SpaceInvaders"})


def make_env(game: str, *, terminal_on_life_loss: bool = True, clip_reward: bool = False) -> gym.Env:
    """One preprocessed game, the same wrapper stack as SB3's ``make_atari_env``.

    Observations are (84, 84, 1) uint8. ``clip_reward`` defaults to False because our own
    loops record the raw reward and clip it themselves.
    """
    env = gym.make(env_id(game))
    expected = n_actions(game)
    if env.action_space.n != expected:
        raise RuntimeError(
            f"{env_id(game)} from ale-py has {env.action_space.n} actions, but the study expects "
            f"{expected}. Check the installed ale-py version."
        )
    env = Monitor(env)
    return AtariWrapper(env, terminal_on_life_loss=terminal_on_life_loss, clip_reward=clip_reward)


class _Screen(gym.Env):
    """A stand-in env with the emulator's RGB screen space, so that a :class:`WarpFrame` exists
    outside an emulator (see :func:`observation_frame`)."""

    observation_space = gym.spaces.Box(0, 255, (210, 160, 3), np.uint8)
    action_space = gym.spaces.Discrete(1)


_WARP: WarpFrame | None = None


def observation_frame(rgb: np.ndarray) -> np.ndarray:
    """One RGB screen uint8 (210, 160, 3) -> the factory's observation frame uint8 (84, 84).

    It is the very ``WarpFrame.observation`` that :func:`make_env`'s wrapper stack applies
    (RGB -> gray, then an ``INTER_AREA`` resize to 84x84), for screens recorded elsewhere (an
    importer). The factory max-pools the last two RGB screens of a frame skip *before* this
    (SB3's ``MaxAndSkipEnv``), so a caller pools with ``np.maximum`` on RGB first, then calls this.
    """
    global _WARP
    if _WARP is None:
        _WARP = WarpFrame(_Screen(), width=FRAME_SHAPE[1], height=FRAME_SHAPE[0])
    return _WARP.observation(rgb)[..., 0]


def make_sb3_vec_env(
    game: str,
    n_envs: int,
    seed: int,
    *,
    terminal_on_life_loss: bool = True,
    clip_reward: bool = True,
    subprocess: bool = False,
) -> VecEnv:
    """N games as an SB3 ``VecEnv`` with ``VecFrameStack(4)``: obs (N, 84, 84, 4) uint8.

    Env ``i`` is seeded with ``seed + i`` at its first reset, as ``make_atari_env`` does.
    """
    thunks = [
        partial(make_env, game, terminal_on_life_loss=terminal_on_life_loss, clip_reward=clip_reward)
        for _ in range(n_envs)
    ]
    venv: VecEnv = SubprocVecEnv(thunks) if subprocess else DummyVecEnv(thunks)
    venv.seed(seed)
    return VecFrameStack(venv, n_stack=STACK)


def _find_wrapper(env: gym.Env, cls: type) -> gym.Wrapper | None:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, cls):
            return env
        env = env.env
    return None


def check_actions(game: str, n: int, selected: np.ndarray, active: np.ndarray) -> None:
    """Refuse selected actions outside [0, n) in active slots, before any emulator sees them."""
    bad = (selected < 0) | (selected >= n)
    if np.any(bad & active):
        raise ValueError(f"player returned action(s) {np.unique(selected[bad]).tolist()} outside {game}'s {n} actions")


class EpisodeSpecLike(Protocol):
    """What an env needs of a pending episode to choose among them: its seed."""

    seed: int


@dataclass
class StepResult:
    """What one lockstep step returns, for the slots that were active. All arrays have shape (n_envs,).

    ``taken`` int64: the action sent to the emulator; ``repeated`` bool: the sticky repeat fired;
    ``reward`` float32: raw game reward; ``lives`` int16; ``done`` bool: the trajectory ended at
    this step; ``truncated`` bool: it ended because ``max_steps`` was reached.
    """

    taken: np.ndarray
    repeated: np.ndarray
    reward: np.ndarray
    lives: np.ndarray
    done: np.ndarray
    truncated: np.ndarray

    @classmethod
    def empty(cls, n: int) -> StepResult:
        """A result for ``n`` slots with none stepped: ``taken`` -1, the rest zero."""
        return cls(taken=np.full(n, -1, np.int64), repeated=np.zeros(n, bool), reward=np.zeros(n, np.float32),
                   lives=np.zeros(n, np.int16), done=np.zeros(n, bool), truncated=np.zeros(n, bool))


@runtime_checkable
class LockstepEnv(Protocol):
    """What :func:`make_vec_env` returns and :func:`~bc_lightning.rollout.rollout` plays: the
    in-process :class:`AtariVecEnv` and the worker-process
    :class:`~bc_lightning.envs_workers.ParallelAtariVecEnv` alike.

    ``obs`` uint8 (n_envs, 4, 84, 84): each slot's next observation; ``active`` bool (n_envs,):
    the slots playing a trajectory. :meth:`choose` picks which of the pending episodes (each with a
    ``seed``) a free slot plays next, by index; :meth:`begin` starts it, and the slot is active
    after :meth:`wait`, or, on an env that plays a start over several steps, after a later
    :meth:`step`.
    """

    game: str
    n_envs: int
    n_actions: int
    rules: EnvRules
    obs: np.ndarray
    active: np.ndarray

    def choose(self, slot: int, specs: Sequence[EpisodeSpecLike]) -> int: ...

    def begin(self, i: int, seed: int, n_random: int = 0) -> None: ...

    def wait(self) -> None: ...

    def step(self, selected: np.ndarray) -> StepResult: ...

    def close(self) -> None: ...


class AtariVecEnv:
    """N games in lockstep, each slot playing one trajectory at a time under our protocol.

    A slot's trajectory starts with :meth:`begin`: a real reset seeded with the trajectory's seed,
    then ``n_random`` uniformly random actions whose frames stay in the frame stack. From then on
    :meth:`step` takes the player's *selected* action per slot, applies sticky actions (with
    probability ``sticky_p`` the previous taken action is taken again, once a previous action
    exists), steps the emulator, and updates the stack. The trajectory ends at the first life loss
    (``terminal_on_life_loss``), at game over, or after ``max_steps`` recorded steps.

    During the random phase a life loss does not end the trajectory: the game goes on exactly as
    SB3's auto-resetting ``VecEnv`` does (FIRE on the new life, frame stack zeroed), so the
    recorded part starts from the state the random actions led to. A game over during the random
    phase resets the game again from the emulator's continuing RNG, again as SB3 does.

    All randomness of a trajectory (no-op count via the env seed, random actions, sticky draws)
    derives from its seed alone, so any trajectory can be regenerated by itself.
    """

    def __init__(
        self,
        game: str,
        n_envs: int,
        rules: EnvRules = PAPER_RULES,
        *,
        obs_out: np.ndarray | None = None,
    ) -> None:
        """``rules``: sticky actions, life-loss rule and step cap. ``obs_out``: an optional
        (n_envs, 4, 84, 84) uint8 buffer to hold :attr:`obs` (shared memory, when a worker process
        plays these slots for :class:`ParallelAtariVecEnv`)."""
        self.game = game
        self.n_envs = n_envs
        self.n_actions = n_actions(game)
        self.rules = rules
        self.sticky_p = rules.sticky_p
        self.terminal_on_life_loss = rules.terminal_on_life_loss
        self.max_steps = rules.max_steps
        self.envs = [make_env(game, terminal_on_life_loss=rules.terminal_on_life_loss) for _ in range(n_envs)]
        self.fast_reseed = game in FAST_RESEED_GAMES
        # gym.make has loaded the ROM already; for a fast-reseed game the first trajectory need
        # not load it a second time (tests/test_envs.py checks a fresh env as well).
        self._loaded = [self.fast_reseed] * n_envs
        self._life_wrappers = [_find_wrapper(e, EpisodicLifeEnv) for e in self.envs]
        #: (n_envs, 4, 84, 84) uint8: the observation each slot's player acts on next.
        self.obs = np.zeros((n_envs, STACK, *FRAME_SHAPE), dtype=np.uint8) if obs_out is None else obs_out
        if self.obs.shape != (n_envs, STACK, *FRAME_SHAPE) or self.obs.dtype != np.uint8:
            raise ValueError(f"obs_out must be uint8 {(n_envs, STACK, *FRAME_SHAPE)}, got {self.obs.dtype} {self.obs.shape}")
        self.active = np.zeros(n_envs, dtype=bool)
        self.steps = np.zeros(n_envs, dtype=np.int64)
        self._prev = np.full(n_envs, -1, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * n_envs
        #: Per slot: the random actions taken at the start of the current trajectory.
        self.random_actions: list[list[int]] = [[] for _ in range(n_envs)]

    def _push(self, i: int, frame: np.ndarray) -> None:
        self.obs[i, :-1] = self.obs[i, 1:]
        self.obs[i, -1] = frame[..., 0]

    def _reset(self, i: int, seed: int | None) -> None:
        life = self._life_wrappers[i]
        if seed is not None and life is not None:
            # EpisodicLifeEnv turns a reset after a life loss into a no-op step; a new trajectory
            # must start a new game so that it depends on its own seed only.
            life.was_real_done = True
        if seed is not None and self.fast_reseed and self._loaded[i]:
            # Same numpy RNG state as reset(seed=seed) would give, without reloading the ROM.
            self.envs[i].unwrapped.seed_game(seed)
            frame, _ = self.envs[i].reset()
        else:
            frame, _ = self.envs[i].reset(seed=seed)
            self._loaded[i] = True
        self.obs[i] = 0
        self._push(i, frame)

    def choose(self, slot: int, specs: Sequence[EpisodeSpecLike]) -> int:
        """Slots here play the pending episodes in their order: the last of ``specs`` (the queue's end)."""
        return len(specs) - 1

    def begin(self, i: int, seed: int, n_random: int = 0) -> None:
        """Start a new trajectory in slot ``i`` from ``seed``, after ``n_random`` random actions."""
        if seed < 0:
            raise ValueError(f"seeds must be non-negative, got {seed}")
        rng = np.random.default_rng(seed)
        self._rngs[i] = rng
        self._reset(i, seed)
        self._prev[i] = -1
        actions = rng.integers(0, self.n_actions, size=n_random).tolist()
        for a in actions:
            frame, _, terminated, truncated, _ = self.envs[i].step(a)
            if terminated or truncated:
                self._reset(i, None)
            else:
                self._push(i, frame)
            self._prev[i] = a
        self.random_actions[i] = actions
        self.steps[i] = 0
        self.active[i] = True

    def wait(self) -> None:
        """No-op here; :class:`~bc_lightning.envs_workers.ParallelAtariVecEnv` waits for its workers."""

    def step(self, selected: np.ndarray) -> StepResult:
        """Step every active slot with its selected action, shape (n_envs,) int. Inactive slots are ignored."""
        selected = np.asarray(selected, dtype=np.int64)
        check_actions(self.game, self.n_actions, selected, self.active)
        n = self.n_envs
        res = StepResult.empty(n)
        for i in np.flatnonzero(self.active):
            taken, res.repeated[i] = sticky_action(int(selected[i]), int(self._prev[i]), self._rngs[i], self.sticky_p)
            frame, reward, terminated, truncated, _ = self.envs[i].step(taken)
            self._prev[i] = taken
            self.steps[i] += 1
            res.taken[i] = taken
            res.reward[i] = reward
            res.lives[i] = self.envs[i].unwrapped.ale.lives()
            capped = self.steps[i] >= self.max_steps
            if terminated or truncated or capped:
                res.done[i] = True
                res.truncated[i] = bool(truncated or (capped and not terminated))
                self.active[i] = False
            else:
                self._push(i, frame)
        return res

    def close(self) -> None:
        for e in self.envs:
            e.close()
