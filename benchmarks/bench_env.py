"""Our lockstep envs against SB3's own vectorized env and the raw emulator, in one run.

    python benchmarks/bench_env.py [--game Breakout] [--envs 8,16] [--threads 1,2] [--steps 4000]

All step random actions at frame skip 4 with no player in the loop: the factory's in-process
``AtariVecEnv`` (``env_backend=python``, 0 workers) and the C++ ``ThreadedAtariVecEnv``
(``env_backend=ale_vector``) at each thread count, for each number of slots, then SB3. Both of ours
run the rollout's slot schedule: a slot that ends starts the next pending episode, which the env
chooses (``choose``), and an episode counts its recorded steps only (random starts excluded).
"""

from __future__ import annotations

import argparse

import numpy as np
from common import Timer, raw_emulator_steps_per_s
from stable_baselines3.common.env_util import make_atari_env
from stable_baselines3.common.vec_env import VecFrameStack

from bc_lightning.env_rules import EnvRules
from bc_lightning.envs import AtariVecEnv
from bc_lightning.envs_ale_vector import ThreadedAtariVecEnv
from bc_lightning.rollout import EpisodeSpec


def ours(env, steps: int) -> float:
    """Recorded agent steps/s of a lockstep env under the rollout's schedule, random actions."""
    rng = np.random.default_rng(0)
    queue = [EpisodeSpec(i, 1 + i, 0) for i in range(100_000)][::-1]

    def start(slots) -> None:
        for i in slots:
            spec = queue.pop(env.choose(int(i), queue))
            env.begin(int(i), spec.seed)
        env.wait()

    done = 0
    with Timer() as t:
        start(range(env.n_envs))
        while done < steps:
            active = int(env.active.sum())
            res = env.step(rng.integers(0, env.n_actions, env.n_envs))
            done += active
            start(np.flatnonzero(res.done))
    env.close()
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
    ap.add_argument("--envs", default="8,16")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--steps", type=int, default=4000)
    a = ap.parse_args()
    rules = EnvRules(sticky_p=0.25)
    raw = raw_emulator_steps_per_s(a.game)
    print(f"{a.game}, random actions, agent steps/s (frame skip 4):")
    print(f"  raw emulator (1 process)              {raw:8.0f}")
    for n in (int(x) for x in a.envs.split(",")):
        base = ours(AtariVecEnv(a.game, n, rules), a.steps)
        print(f"  {n:2d} slots, AtariVecEnv (python)       {base:8.0f}   = {base / raw:.2f}x raw")
        for th in (int(x) for x in a.threads.split(",")):
            v = ours(ThreadedAtariVecEnv(a.game, n, rules, threads=th), a.steps)
            print(f"  {n:2d} slots, ale_vector, {th:2d} thread(s)    {v:8.0f}   = {v / base:.2f}x python, {v / raw:.2f}x raw")
    s = sb3(a.game, 8, a.steps)
    print(f"  SB3 make_atari_env(8) + VecFrameStack {s:8.0f}   = {s / raw:.2f}x raw")


if __name__ == "__main__":
    main()
