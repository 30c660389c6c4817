"""The lockstep env on ale-py's ``AtariVectorEnv``: the games emulated in C++ threads, every rule in Python.

:class:`ThreadedAtariVecEnv` gives the same trajectories, byte for byte, as
:class:`~bc_lightning.envs.AtariVecEnv` (SB3's ``AtariWrapper`` stack), for the games in
:data:`ALE_VECTOR_GAMES`. The C++ side only emulates: four frames per agent step with a max over
the last two RGB frames (SB3's ``MaxAndSkipEnv`` order), and a reset that plays a number of single
no-op frames. Python applies everything else, in SB3's order and with SB3's control flow: the
gray conversion and ``INTER_AREA`` resize (the factory's own ``WarpFrame``), the frame stack, the
life-loss rule and its no-op step, FIRE on reset, sticky actions on the *taken* action, the random
starts, the ALE's 108,000-frame truncation and the step cap.

Two things cannot be asked of the C++ env directly, and are solved here:

* **The no-op count.** SB3 draws 1-30 no-ops from the Atari env's numpy RNG; the C++ env draws its
  own from a ``std::mt19937`` per env. That stream is replayed in Python (:class:`_NoopStream`,
  checked against the emulator's frame counter on every reset), so the env knows each slot's next
  count. A new trajectory goes to a slot whose next count is the trajectory's own
  (:meth:`ThreadedAtariVecEnv.choose`); where none matches, the slot's stream is advanced by extra
  soft resets, which leave no trace in the fast-reseed games, or a seeded reset (a ROM reload)
  starts a stream that draws the count at once.
* **Stepping some slots only.** Every C++ step moves every env, so a slot's start (its reset,
  FIRE and random actions) runs in the same ticks as the others' agent steps: :meth:`begin` only
  queues it, and the slot becomes :attr:`active` once its start is played. The rollout opens an
  episode for a slot when it turns active.

A trajectory that reaches a state the C++ env cannot reproduce exactly (a truncation inside a
frame skip, or a game over during the FIRE after a reset) is replayed from its seed in an
in-process :class:`~bc_lightning.envs.AtariVecEnv` and finishes there.
"""

from __future__ import annotations

import logging
from collections.abc import Generator, Sequence
from dataclasses import dataclass
from functools import lru_cache

import gymnasium as gym
from gymnasium.utils import seeding
import numpy as np

from bc_lightning.env_rules import PAPER_RULES, EnvRules, sticky_action
from bc_lightning.envs import FAST_RESEED_GAMES, FRAME_SHAPE, STACK, AtariVecEnv, StepResult, check_actions, observation_frame
from bc_lightning.games import GAMES, action_labels, env_id, n_actions

log = logging.getLogger(__name__)

#: Games whose trajectories on this env are byte-identical to :class:`~bc_lightning.envs.AtariVecEnv`'s:
#: all eight (tests/test_envs_ale_vector.py plays each over many seeds, reused slots, random starts
#: and whole games included). On the :data:`~bc_lightning.envs.FAST_RESEED_GAMES` a trajectory starts
#: with a soft reset, as in the factory; on BeamRider and Seaquest with a ROM reload, as in the factory.
ALE_VECTOR_GAMES = frozenset(GAMES)

#: ALE's own episode cap in ``<Game>NoFrameskip-v4`` (its ``max_num_frames_per_episode``): the
#: factory's episode is truncated at the frame that reaches it, even inside a frame skip.
MAX_EPISODE_FRAMES = 108_000
#: Frames per agent step (SB3's ``MaxAndSkipEnv``), and SB3's ``NoopResetEnv`` maximum.
FRAME_SKIP = 4
NOOP_MAX = 30
#: The C++ env draws its no-op count uniformly from [0, _CPP_NOOP_RANGE - 1].
_CPP_NOOP_RANGE = NOOP_MAX + 1


def rom_name(game: str) -> str:
    """``Breakout`` -> ``breakout``, ``MsPacman`` -> ``ms_pacman``: the ROM name ale-py's vector env takes."""
    return gym.spec(env_id(game)).kwargs["game"]


def cpp_vector_env(game: str, n_envs: int, threads: int = 1):
    """ale-py's ``AtariVectorEnv`` on the RGB path this module builds on: four frames per step with a
    max over the last two RGB screens, uint8 (n_envs, 1, 210, 160, 3) observations, and no rule of
    SB3's applied in C++ (those are all applied here)."""
    from ale_py.vector_env import AtariVectorEnv

    return AtariVectorEnv(
        rom_name(game), n_envs, num_threads=max(1, threads), grayscale=False, img_height=210, img_width=160,
        stack_num=1, frameskip=FRAME_SKIP, maxpool=True, noop_max=_CPP_NOOP_RANGE, use_fire_reset=False,
        episodic_life=False, reward_clipping=False, repeat_action_probability=0.0,
        # The ALE's own cap is applied here, frame-exactly, so the C++ env must never cut an episode.
        max_num_frames_per_episode=10**9,
    )


@lru_cache(maxsize=65536)
def first_noops(seed: int) -> int:
    """The no-op count (1-30) of a trajectory's first reset in the factory: SB3's ``NoopResetEnv``
    draws it from the Atari env's numpy RNG right after ``seed_game(seed)``."""
    return int(_atari_np_random(seed).integers(1, NOOP_MAX + 1))


def _atari_np_random(seed: int) -> np.random.Generator:
    """The numpy RNG that ale-py's ``AtariEnv.seed_game(seed)`` gives the env: gymnasium's
    ``seeding.np_random`` of the first 32-bit word of ``SeedSequence(seed)``."""
    np_seed, _ = np.random.SeedSequence(seed).generate_state(n_words=2)
    return seeding.np_random(int(np_seed))[0]


#: How far into the queue :meth:`ThreadedAtariVecEnv.choose` looks for a trajectory that fits a slot.
CHOOSE_WINDOW = 128
#: A seeded reset (a ROM reload, about 0.1 s) costs about as much as this many soft resets.
MAX_SOFT_RESETS = 8


@lru_cache(maxsize=None)
def stream_seed(k: int) -> int:
    """The smallest C++ env seed whose seeded reset plays ``k`` no-ops."""
    for seed in range(1_000_000):
        if _NoopStream(seed).pop() == k:
            return seed
    raise RuntimeError(f"no seed below 1,000,000 draws {k} no-ops")


class _NoopStream:
    """The no-op counts one C++ env will draw at its next resets, replayed in Python.

    The C++ env seeds a ``std::mt19937`` with the seed of its last seeded reset, and each reset
    draws ``uniform_int_distribution(0, 30)`` from it; libstdc++ maps a 32-bit word ``x`` to
    ``(x * 31) >> 32``, redrawing in the rare case that Lemire's rejection asks for it. numpy's
    MT19937 with legacy seeding is the same generator.
    """

    _THRESHOLD = (2**32 - _CPP_NOOP_RANGE) % _CPP_NOOP_RANGE

    def __init__(self, seed: int) -> None:
        self._bits = np.random.MT19937(0)
        self._bits._legacy_seeding(seed)
        self._ahead: list[int] = []

    def _draw(self) -> int:
        while True:
            product = int(self._bits.random_raw()) * _CPP_NOOP_RANGE
            low = product & 0xFFFFFFFF
            if low >= _CPP_NOOP_RANGE or low >= self._THRESHOLD:
                return product >> 32

    def peek(self, n: int) -> list[int]:
        """The next ``n`` counts, without consuming them."""
        while len(self._ahead) < n:
            self._ahead.append(self._draw())
        return self._ahead[:n]

    def pop(self) -> int:
        """The count the env's next reset draws."""
        self.peek(1)
        return self._ahead.pop(0)

    def burns_until(self, k: int, limit: int) -> int | None:
        """How many resets come before the first that draws ``k``, if fewer than ``limit``."""
        ahead = self.peek(limit)
        return ahead.index(k) if k in ahead else None


@dataclass
class _Tick:
    """One slot's result of one C++ step: the max-pooled RGB screen uint8 (210, 160, 3), the raw
    reward, the game over (``terminated``), SB3's truncation at :data:`MAX_EPISODE_FRAMES`, and
    the lives after it."""

    rgb: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    lives: int


class _Replay(Exception):
    """The slot's trajectory must be replayed in the in-process env (see the module docstring)."""


#: A slot's start, as a coroutine: it yields ("reset", no-op count) or ("step", action) and is
#: sent back the screen after the reset, or the :class:`_Tick` of the step.
_Start = Generator[tuple[str, int], object, None]


class ThreadedAtariVecEnv:
    """N games in lockstep on ale-py's C++ vector env; the same interface and trajectories as
    :class:`~bc_lightning.envs.AtariVecEnv` (see the module docstring for how).

    ``threads``: the C++ emulator threads. Only for :data:`ALE_VECTOR_GAMES`.
    """

    def __init__(self, game: str, n_envs: int, rules: EnvRules = PAPER_RULES, *, threads: int = 1,
                 obs_out: np.ndarray | None = None, active_out: np.ndarray | None = None) -> None:
        """``obs_out`` (n_envs, 4, 84, 84) uint8 and ``active_out`` (n_envs,) bool: optional arrays
        to hold :attr:`obs` and :attr:`active` (a lane's part of :class:`LanedAtariVecEnv`'s)."""
        if game not in ALE_VECTOR_GAMES:
            raise ValueError(f"{game} is not exact on the ALE vector env; the exact games are {sorted(ALE_VECTOR_GAMES)}")
        self.game = game
        self.n_envs = n_envs
        self.n_actions = n_actions(game)
        self.rules = rules
        self._fire = "FIRE" in action_labels(game)
        # Games whose factory reloads the ROM for every trajectory; here too (see _noop_reset).
        self._reload = game not in FAST_RESEED_GAMES
        self._fresh = np.zeros(n_envs, dtype=bool)
        self._cpp = cpp_vector_env(game, n_envs, threads)
        if self._cpp.single_action_space.n != self.n_actions:
            raise RuntimeError(f"ale-py's vector env gives {game} {self._cpp.single_action_space.n} actions, "
                               f"the study expects {self.n_actions}")
        self.obs = np.zeros((n_envs, STACK, *FRAME_SHAPE), dtype=np.uint8) if obs_out is None else obs_out
        self.active = np.zeros(n_envs, dtype=bool) if active_out is None else active_out
        self.steps = np.zeros(n_envs, dtype=np.int64)
        self.random_actions: list[list[int]] = [[] for _ in range(n_envs)]
        self._prev = np.full(n_envs, -1, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * n_envs
        self._np_random: list[np.random.Generator | None] = [None] * n_envs
        # EpisodicLifeEnv's state, per slot.
        self._lives = np.zeros(n_envs, dtype=np.int64)
        self._real_done = np.ones(n_envs, dtype=bool)
        # The C++ side, per env: its last screen, lives and episode frame number, whether its game
        # is over (it then resets instead of stepping at the next tick), and its no-op stream.
        self._rgb = np.zeros((n_envs, 210, 160, 3), np.uint8)
        self._cpp_lives = np.zeros(n_envs, dtype=np.int64)
        self._frame = np.zeros(n_envs, dtype=np.int64)
        # An env never reset counts as over: its first step resets it.
        self._over = np.ones(n_envs, dtype=bool)
        # Unknown (None) until the env's first seeded reset, which every slot's first start is.
        self._noops: list[_NoopStream | None] = [None] * n_envs
        self._reset_once = False
        # Slots whose start is being played, their pending request, and the specs they started from.
        self._starts: dict[int, _Start] = {}
        self._request: dict[int, tuple[str, int]] = {}
        self._begun: dict[int, tuple[int, int]] = {}
        self._history: list[list[int]] = [[] for _ in range(n_envs)]
        # Slots whose trajectory finishes in an in-process env (a replay), by slot.
        self._replayed: dict[int, AtariVecEnv] = {}
        self._in_flight: tuple | None = None

    # -- the C++ side ---------------------------------------------------------------------------

    def _apply(self, result: tuple, expect: dict[int, int] | None = None) -> tuple[np.ndarray, ...]:
        """Store a C++ reset's or step's per-env results by env id; check the no-op counts ``expect``."""
        if len(result) == 2:
            obs, info = result
            reward = terminated = truncated = None
        else:
            obs, reward, terminated, truncated, info = result
        ids = np.asarray(info["env_id"])
        self._rgb[ids] = obs[:, 0]
        self._cpp_lives[ids] = info["lives"]
        self._frame[ids] = info["episode_frame_number"]
        for i, k in (expect or {}).items():
            if self._frame[i] != k:
                raise RuntimeError(
                    f"ale-py's vector env played {self._frame[i]} no-ops in env {i}, {k} were predicted: this "
                    "ale-py build draws them differently; use env_backend=python")
        if reward is None:
            return ()
        out_r = np.zeros(self.n_envs, np.float64)
        out_t = np.zeros(self.n_envs, bool)
        out_r[ids] = reward
        out_t[ids] = terminated
        return out_r, out_t

    def _reset_to(self, slots: dict[int, int], reload: dict[int, int] | None = None) -> None:
        """Reset each slot so that it plays the given no-op count; ``reload``: slots (and counts)
        whose ROM is reloaded. On a fast-reseed game neither a soft reset nor a reloaded ROM leaves
        a trace, so: as many soft resets as the slot's stream needs to reach the count, batched
        over the slots, or where that is more than :data:`MAX_SOFT_RESETS`, one seeded reset
        (a ROM reload) onto a stream that starts with the count."""
        burns = {i: self._noops[i].burns_until(k, MAX_SOFT_RESETS) if self._noops[i] else None
                 for i, k in slots.items()}
        left = {i: MAX_SOFT_RESETS + 1 if b is None else b + 1 for i, b in burns.items()}
        reload = {**(reload or {}), **{i: slots[i] for i, n in left.items() if n > MAX_SOFT_RESETS}}
        if reload or not self._reset_once:
            # ale-py's first reset must reset every env: the others get a seed of their own.
            if not self._reset_once:
                reload = {**{i: None for i in range(self.n_envs) if i not in left}, **reload}
                left = {i: n for i, n in left.items() if i not in reload}
                self._reset_once = True
            mask = np.zeros(self.n_envs, bool)
            ids = sorted(reload)
            mask[ids] = True
            seeds = np.array([i if reload[i] is None else stream_seed(reload[i]) for i in ids], np.int64)
            for i, s in zip(ids, seeds):
                self._noops[i] = _NoopStream(int(s))
            self._apply(self._cpp.reset(seed=seeds, options={"reset_mask": mask}),
                        expect={i: self._noops[i].pop() for i in ids})
            self._over[ids] = False
            left = {i: n for i, n in left.items() if i not in reload}
        while left:
            mask = np.zeros(self.n_envs, bool)
            ids = sorted(left)
            mask[ids] = True
            expect = {i: self._noops[i].pop() for i in ids}
            self._apply(self._cpp.reset(options={"reset_mask": mask}), expect=expect)
            self._over[ids] = False
            left = {i: n - 1 for i, n in left.items() if n > 1}

    # -- the SB3 wrapper stack, per slot, as coroutines ------------------------------------------

    def _noop_reset(self, i: int) -> Generator[tuple[str, int], object, np.ndarray]:
        """``NoopResetEnv.reset`` over ``AtariEnv.reset``: returns the last no-op's screen.

        On a game the factory fully resets (not :data:`~bc_lightning.envs.FAST_RESEED_GAMES`), a
        trajectory's first reset reloads the ROM, as the factory's does. A later one (a game over
        in the random phase) is a soft reset there too, which keeps RAM of the game before: it can
        only be played here if the slot's stream draws the count at once, else it is replayed."""
        k = int(self._np_random[i].integers(1, NOOP_MAX + 1))
        if self._reload and self._fresh[i]:
            self._fresh[i] = False
            yield ("reload", k)
        else:
            if self._reload and self._noops[i].peek(1)[0] != k:
                raise _Replay
            yield ("reset", k)
        return self._rgb[i].copy()

    def _skip_step(self, i: int, action: int) -> Generator[tuple[str, int], object, _Tick]:
        """``MaxAndSkipEnv.step``: four frames of ``action``."""
        if self._cut_inside_skip(i):
            raise _Replay
        tick = yield ("step", action)
        return tick

    def _cut_inside_skip(self, i: int) -> bool:
        """The ALE's frame cap falls inside slot ``i``'s next frame skip, which the C++ env would
        play whole: the slot must be replayed to be exact."""
        return bool(0 < MAX_EPISODE_FRAMES - self._frame[i] < FRAME_SKIP)

    def _life_step(self, i: int, action: int) -> Generator[tuple[str, int], object, tuple[np.ndarray, bool, bool]]:
        """``EpisodicLifeEnv.step`` over ``MaxAndSkipEnv.step``."""
        t = yield from self._skip_step(i, action)
        return t.rgb, self._life_lost(i, t.terminated, t.truncated), t.truncated

    def _life_lost(self, i: int, terminated: bool, truncated: bool) -> bool:
        """``EpisodicLifeEnv.step``'s bookkeeping after a step of slot ``i``: whether it terminates
        (a game over, or a life lost where the rules end an episode there)."""
        if not self.rules.terminal_on_life_loss:
            return terminated
        self._real_done[i] = terminated or truncated
        lives = int(self._cpp_lives[i])
        if 0 < lives < self._lives[i]:
            terminated = True
        self._lives[i] = lives
        return terminated

    def _life_reset(self, i: int) -> Generator[tuple[str, int], object, np.ndarray]:
        """``EpisodicLifeEnv.reset``: a real reset after a game over, else a no-op step."""
        if not self.rules.terminal_on_life_loss or self._real_done[i]:
            rgb = yield from self._noop_reset(i)
        else:
            t = yield from self._skip_step(i, 0)
            rgb = t.rgb
            if t.terminated or t.truncated:
                rgb = yield from self._noop_reset(i)
        self._lives[i] = self._cpp_lives[i]
        return rgb

    def _reset(self, i: int) -> Generator[tuple[str, int], object, np.ndarray]:
        """``FireResetEnv.reset`` for a game with FIRE, else ``EpisodicLifeEnv.reset``."""
        if not self._fire:
            rgb = yield from self._life_reset(i)
            return rgb
        yield from self._life_reset(i)
        _, terminated, truncated = yield from self._life_step(i, 1)
        if terminated or truncated:
            yield from self._life_reset(i)
        rgb, terminated, truncated = yield from self._life_step(i, 2)
        if terminated or truncated:
            # SB3 then returns a stale max-pool buffer, which the C++ env does not keep alike.
            raise _Replay
        return rgb

    def _restart(self, i: int) -> Generator[tuple[str, int], object, None]:
        """``AtariVecEnv._reset(i, None)`` within a start: the factory's reset, a zeroed stack."""
        rgb = yield from self._reset(i)
        self.obs[i] = 0
        self._push(i, rgb)

    def _start(self, i: int, seed: int, n_random: int) -> _Start:
        """:meth:`AtariVecEnv.begin`, step for step."""
        rng = np.random.default_rng(seed)
        self._rngs[i] = rng
        self._np_random[i] = _atari_np_random(seed)
        self._real_done[i] = True
        self._fresh[i] = True
        yield from self._restart(i)
        self._prev[i] = -1
        actions = rng.integers(0, self.n_actions, size=n_random).tolist()
        for a in actions:
            rgb, terminated, truncated = yield from self._life_step(i, a)
            if terminated or truncated:
                yield from self._restart(i)
            else:
                self._push(i, rgb)
            self._prev[i] = a
        self.random_actions[i] = actions

    # -- the lockstep interface -----------------------------------------------------------------

    def _push(self, i: int, rgb: np.ndarray) -> None:
        self.obs[i, :-1] = self.obs[i, 1:]
        self.obs[i, -1] = observation_frame(rgb)

    def choose(self, slot: int, specs: Sequence) -> int:
        """Which of the pending ``specs`` slot ``slot`` plays next: one whose first no-op count is
        the slot's next, else the one its stream reaches soonest (ties: the earliest in the queue,
        which is its end), among the next :data:`CHOOSE_WINDOW` in the queue. Every trajectory
        depends on its own seed only, so the order is free."""
        if self._noops[slot] is None or self._reload:  # the start reloads the ROM onto a stream that fits
            return len(specs) - 1
        ahead = self._noops[slot].peek(4 * _CPP_NOOP_RANGE)
        best, best_burns = len(specs) - 1, None
        for j in range(len(specs) - 1, max(-1, len(specs) - 1 - CHOOSE_WINDOW), -1):
            k = first_noops(specs[j].seed)
            burns = ahead.index(k) if k in ahead else len(ahead)
            if best_burns is None or burns < best_burns:
                best, best_burns = j, burns
                if burns == 0:
                    break
        return best

    def begin(self, i: int, seed: int, n_random: int = 0) -> None:
        """Queue a new trajectory in slot ``i``; it turns :attr:`active` once its start is played."""
        if seed < 0:
            raise ValueError(f"seeds must be non-negative, got {seed}")
        old = self._replayed.pop(i, None)
        if old is not None:
            old.close()
        self.active[i] = False
        self._history[i] = []
        self._begun[i] = (seed, n_random)
        self._starts[i] = self._start(i, seed, n_random)
        self._advance(i, None)

    def _advance(self, i: int, sent: object) -> None:
        """Run slot ``i``'s start to its next request (a reset waits for :meth:`_settle`), or to its end."""
        try:
            self._request[i] = self._starts[i].send(sent)
        except StopIteration:
            del self._starts[i]
            self._request.pop(i, None)
            self.steps[i] = 0
            self.active[i] = True
        except _Replay:
            self._replay(i)

    def _settle(self) -> None:
        """Play every pending reset request, in batched C++ resets (its threads reset the envs side
        by side), until every starting slot waits for a step or has ended its start."""
        while resets := {i: r for i, r in self._request.items() if r[0] != "step"}:
            self._reset_to({i: k for i, (kind, k) in resets.items() if kind == "reset"},
                           reload={i: k for i, (kind, k) in resets.items() if kind == "reload"})
            for i in resets:
                self._advance(i, None)

    def _replay(self, i: int) -> None:
        """Play slot ``i``'s trajectory so far again in an in-process env, and finish it there."""
        seed, n_random = self._begun[i]
        self._starts.pop(i, None)
        self._request.pop(i, None)
        env = AtariVecEnv(self.game, 1, self.rules)
        env.begin(0, seed, n_random)
        for a in self._history[i]:
            env.step(np.array([a]))
        log.info("slot %d (seed %d) finishes in the in-process env: its next step is not exact on the C++ env", i, seed)
        self._replayed[i] = env
        self.obs[i] = env.obs[0]
        self.random_actions[i] = env.random_actions[0]
        self.steps[i] = env.steps[0]
        self.active[i] = True

    def wait(self) -> None:
        """Play the resets of the slots just begun; the rest of a start is played in :meth:`step`."""
        self._settle()

    def step(self, selected: np.ndarray) -> StepResult:
        """Step every active slot with its selected action, shape (n_envs,) int, and every
        starting slot with its start's next action, in one C++ step: :meth:`send`, then :meth:`recv`."""
        self.send(selected)
        return self.recv()

    def send(self, selected: np.ndarray) -> None:
        """Start a step (see :meth:`step`); the C++ threads emulate it while this thread goes on."""
        selected = np.asarray(selected, dtype=np.int64)
        check_actions(self.game, self.n_actions, selected, self.active)
        n = self.n_envs
        res = StepResult.empty(n)
        for i in [int(i) for i in np.flatnonzero(self.active)]:
            if i not in self._replayed and self._cut_inside_skip(i):
                self._replay(i)
        cpp_slots = [int(i) for i in np.flatnonzero(self.active) if int(i) not in self._replayed]
        actions = np.zeros(n, np.int64)
        for i in cpp_slots:
            actions[i], res.repeated[i] = sticky_action(int(selected[i]), int(self._prev[i]), self._rngs[i], self.rules.sticky_p)
            self._history[i].append(int(selected[i]))
        for i, (_, a) in self._request.items():
            actions[i] = a  # every request is a step here: _settle has played the resets
        # An env whose game is over resets instead of stepping; only an idle slot can be one.
        autoreset = {int(i): self._noops[int(i)].pop() for i in np.flatnonzero(self._over) if self._noops[int(i)]}
        self._cpp.send(actions)
        self._in_flight = (selected, res, cpp_slots, actions, autoreset)

    def recv(self) -> StepResult:
        """Finish the step :meth:`send` started: the slots' results, as :meth:`step` returns them."""
        selected, res, cpp_slots, actions, autoreset = self._in_flight
        self._in_flight = None
        replayed = [i for i in self._replayed if self.active[i]]
        reward, over = self._apply(self._cpp.recv(), expect=autoreset)
        self._over = over.copy()
        truncated = self._frame >= MAX_EPISODE_FRAMES
        for i in cpp_slots:
            self._record(i, int(actions[i]), res, reward[i], bool(over[i]), bool(truncated[i]))
        for i in list(self._request):
            tick = _Tick(self._rgb[i].copy(), float(reward[i]), bool(over[i]), bool(truncated[i]), int(self._cpp_lives[i]))
            self._request.pop(i)
            self._advance(i, tick)
        for i in replayed:
            self._record_replayed(i, self._replayed[i], int(selected[i]), res)
        self._settle()
        return res

    def _record(self, i: int, taken: int, res: StepResult, reward: float, over: bool, truncated: bool) -> None:
        """Slot ``i``'s agent step, with :meth:`AtariVecEnv.step`'s ending rules."""
        terminated = self._life_lost(i, over, truncated)
        self._prev[i] = taken
        self.steps[i] += 1
        res.taken[i] = taken
        res.reward[i] = reward
        res.lives[i] = self._cpp_lives[i]
        capped = self.steps[i] >= self.rules.max_steps
        if terminated or truncated or capped:
            res.done[i] = True
            res.truncated[i] = bool(truncated or (capped and not terminated))
            self.active[i] = False
        else:
            self._push(i, self._rgb[i])

    def _record_replayed(self, i: int, env: AtariVecEnv, selected: int, res: StepResult) -> None:
        r = env.step(np.array([selected]))
        self.obs[i] = env.obs[0]
        self.steps[i] = env.steps[0]
        for name in ("taken", "repeated", "reward", "lives", "done", "truncated"):
            getattr(res, name)[i] = getattr(r, name)[0]
        if r.done[0]:
            self.active[i] = False

    def close(self) -> None:
        self._cpp.close()
        for env in self._replayed.values():
            env.close()


class LanedAtariVecEnv:
    """N slots in lanes, each lane a :class:`ThreadedAtariVecEnv` with C++ threads of its own.

    :func:`~bc_lightning.rollout.rollout` plays the lanes in turn: it sends one lane's step, then
    decides for the next lane while the first one's games are emulated, so on a CPU the player's
    forward pass and the emulators run side by side. Slot ``j`` of lane ``l`` is slot
    ``l * lane_size + j`` here; as a plain :class:`~bc_lightning.envs.LockstepEnv` (:meth:`step`)
    it steps every lane. Lanes change no result: every trajectory depends on its seed alone.
    """

    def __init__(self, game: str, n_envs: int, rules: EnvRules = PAPER_RULES, *, lanes: int = 2,
                 threads: int = 1) -> None:
        lanes = max(1, min(lanes, n_envs))
        self.game = game
        self.n_envs = n_envs
        self.n_actions = n_actions(game)
        self.rules = rules
        self.obs = np.zeros((n_envs, STACK, *FRAME_SHAPE), dtype=np.uint8)
        self.active = np.zeros(n_envs, dtype=bool)
        bounds = np.linspace(0, n_envs, lanes + 1).astype(int)
        self._bounds = list(zip(bounds[:-1], bounds[1:]))
        self.lanes = [ThreadedAtariVecEnv(game, int(b - a), rules, threads=threads, obs_out=self.obs[a:b],
                                          active_out=self.active[a:b]) for a, b in self._bounds]

    def _lane(self, i: int) -> tuple[ThreadedAtariVecEnv, int]:
        for lane, (a, b) in zip(self.lanes, self._bounds):
            if a <= i < b:
                return lane, i - a
        raise IndexError(i)

    def choose(self, slot: int, specs: Sequence) -> int:
        lane, j = self._lane(slot)
        return lane.choose(j, specs)

    def begin(self, i: int, seed: int, n_random: int = 0) -> None:
        lane, j = self._lane(i)
        lane.begin(j, seed, n_random)

    def wait(self) -> None:
        for lane in self.lanes:
            lane.wait()

    def step(self, selected: np.ndarray) -> StepResult:
        selected = np.asarray(selected, dtype=np.int64)
        for lane, (a, b) in zip(self.lanes, self._bounds):
            lane.send(selected[a:b])
        parts = [lane.recv() for lane in self.lanes]
        return StepResult(*(np.concatenate([getattr(r, f) for r in parts]) for f in
                            ("taken", "repeated", "reward", "lives", "done", "truncated")))

    def close(self) -> None:
        for lane in self.lanes:
            lane.close()
