"""Shared pieces of the benchmarks: the raw-emulator ceiling and a timer."""

from __future__ import annotations

import resource
import time

import ale_py
import gymnasium as gym
import numpy as np

gym.register_envs(ale_py)


def raw_emulator_steps_per_s(game: str, seconds: float = 5.0, seed: int = 0) -> float:
    """Agent steps/s of the bare emulator: 4 ``ale.act`` calls per step, random actions, no
    screen processing, no player. The ceiling every pipeline is measured against."""
    env = gym.make(f"{game}NoFrameskip-v4")
    env.reset(seed=seed)
    ale = env.unwrapped.ale
    actions = env.unwrapped._action_set
    rng = np.random.default_rng(seed)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        a = actions[rng.integers(len(actions))]
        for _ in range(4):
            ale.act(a)
        if ale.game_over():
            ale.reset_game()
        steps += 1
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


class Timer:
    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.s = time.perf_counter() - self.t0


def cpu_seconds() -> float:
    """CPU seconds used so far by this process and its waited-for children (worker processes)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
