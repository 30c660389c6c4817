"""Our environment factory against SB3's own vectorized env and the raw emulator, in one run.

    python benchmarks/bench_env.py [--game Breakout] [--envs 8] [--steps 4000]

All three step random actions at frame skip 4 with no player in the loop.
"""

from __future__ import annotations

import argparse

import numpy as np
from common import Timer, raw_emulator_steps_per_s
from stable_baselines3.common.env_util import make_atari_env
from stable_baselines3.common.vec_env import VecFrameStack

from bc_lightning.env_rules import EnvRules
from bc_lightning.envs import AtariVecEnv


def ours(game: str, n: int, steps: int) -> float:
    env = AtariVecEnv(game, n, EnvRules(sticky_p=0.25))
    rng = np.random.default_rng(0)
    seed = 0
    for i in range(n):
        env.begin(i, seed := seed + 1)
    done = 0
    with Timer() as t:
        while done < steps:
            res = env.step(rng.integers(0, env.n_actions, n))
            done += n
            for i in np.flatnonzero(res.done):
                env.begin(int(i), seed := seed + 1)
    return done / t.s


def sb3(game: str, n: int, steps: int) -> float:
    venv = VecFrameStack(make_atari_env(f"{game}NoFrameskip-v4", n_envs=n, seed=0), 4)
    venv.reset()
    rng = np.random.default_rng(0)
    na = venv.action_space.n
    done = 0
    with Timer() as t:
        while done < steps:
            venv.step(rng.integers(0, na, n))
            done += n
    return done / t.s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--game", default="Breakout")
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--steps", type=int, default=4000)
    a = ap.parse_args()
    raw = raw_emulator_steps_per_s(a.game)
    o = ours(a.game, a.envs, a.steps)
    s = sb3(a.game, a.envs, a.steps)
    print(f"{a.game}, {a.envs} envs, random actions, agent steps/s (frame skip 4):")
    print(f"  raw emulator (1 process)            {raw:8.0f}")
    print(f"  bc_lightning AtariVecEnv            {o:8.0f}   = {o / s:.2f}x SB3, {o / raw:.2f}x raw")
    print(f"  SB3 make_atari_env + VecFrameStack  {s:8.0f}   = {s / raw:.2f}x raw")


if __name__ == "__main__":
    main()
