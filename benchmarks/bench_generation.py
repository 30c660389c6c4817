"""Trajectory generation against the raw emulator and a plain single-env SB3 loop, in one run.

    python benchmarks/bench_generation.py [--game Breakout] [--trajectories 48] [--envs 16]
                                          [--workers 0,2] [--threads 2,4]

Ours: lockstep slots, one batched player call per step, frames written to disk, the paper's start
mix (4:1:1 normal / 75 / 100 random actions). ``env_backend=python`` with ``workers=0`` runs all
emulators in this process, with ``workers=2`` in two worker processes; ``env_backend=ale_vector``
runs them in ale-py's C++ threads, in two lanes that the rollout plays in turn (``--threads``: its
``workers``, 2 lanes of ``max(1, workers // 2)`` threads). Every run writes the same bytes (checked here).
Each wall time includes building the envs (ROM loads), the random phases and the disk writes.
SB3 loop: make_atari_env(n_envs=1) + VecFrameStack, the same player called on each single
observation, nothing stored. Raw: the bare emulator at frame skip 4 with no player.

Each run also gives its CPU seconds (this process and its workers) and its use of the cores (CPU
seconds / wall seconds). The last line measures how much the cores give when the player's forward
pass and the C++ emulator run at once, each in a thread of its own, against each alone: on a
machine whose cores share their resources, two busy cores do less than twice one's work, and no
backend can overlap the player and the games beyond that.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import torch
from common import Timer, cpu_seconds, raw_emulator_steps_per_s
from stable_baselines3.common.env_util import make_atari_env
from stable_baselines3.common.vec_env import VecFrameStack

from bc_lightning.data.dataset_builder import ensure_dataset
from bc_lightning.data.protocol import Protocol
from bc_lightning.envs_ale_vector import cpp_vector_env
from bc_lightning.players import load_embedded


def sb3_loop(game: str, player, steps: int) -> float:
    venv = VecFrameStack(make_atari_env(f"{game}NoFrameskip-v4", n_envs=1, seed=0), 4)
    obs = venv.reset()
    with Timer() as t:
        for _ in range(steps):
            a = player.act(obs.transpose(0, 3, 1, 2))
            obs, _, _, _ = venv.step(a)
    return steps / t.s


def rate_while(work, seconds: float, stop: threading.Event | None = None) -> float:
    """Calls/s of ``work()`` over ``seconds`` (or until ``stop`` is set)."""
    n, t0 = 0, time.perf_counter()
    while (time.perf_counter() - t0 < seconds) if stop is None else not stop.is_set():
        work()
        n += 1
    return n / (time.perf_counter() - t0)


def cores_together(game: str, player, n_envs: int, seconds: float = 4.0) -> tuple[float, float]:
    """The player's forward pass on n_envs observations and one C++ emulator thread stepping n_envs
    games, each alone and then both at once. Returns the two rates at once, each as a fraction of
    its rate alone."""
    env = cpp_vector_env(game, n_envs, threads=1)
    obs = np.random.default_rng(0).integers(0, 255, (n_envs, 4, 84, 84), dtype=np.uint8)
    actions = np.zeros(n_envs, np.int64)

    def emulate() -> None:
        env.send(actions)
        env.recv()

    env.reset(seed=np.arange(n_envs))
    player_alone = rate_while(lambda: player.act(obs), seconds)
    emulator_alone = rate_while(emulate, seconds)
    stop, rates = threading.Event(), []
    thread = threading.Thread(target=lambda: rates.append(rate_while(emulate, 0, stop)))
    thread.start()
    player_both = rate_while(lambda: player.act(obs), seconds)
    stop.set()
    thread.join()
    env.close()
    return player_both / player_alone, rates[0] / emulator_alone


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--game", default="Breakout")
    ap.add_argument("--trajectories", type=int, default=48)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--workers", default="0,2")
    ap.add_argument("--threads", default="2,4", help="ale_vector's workers: 2 lanes of max(1, w // 2) C++ threads")
    ap.add_argument("--torch-threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.torch_threads)
    player = load_embedded(a.game)
    raw = raw_emulator_steps_per_s(a.game)
    runs = [("python", w, f"python, {w} workers") for w in (int(x) for x in a.workers.split(","))]
    runs += [("ale_vector", t, f"ale_vector, 2x{max(1, t // 2)} threads") for t in (int(x) for x in a.threads.split(","))]
    ours, cpu, manifests = {}, {}, set()
    for backend, w, label in runs:
        with tempfile.TemporaryDirectory() as tmp:
            cpu0 = cpu_seconds()
            reader, info = ensure_dataset(a.game, player, Protocol(trajectories=a.trajectories), tmp, n_envs=a.envs,
                                          workers=w, env_backend=backend)
            cpu[label] = (cpu_seconds() - cpu0, info["wall_time_s"])
            manifests.add((Path(reader.root) / "manifest.json").read_bytes())
        ours[label] = info["generated_steps"] / info["wall_time_s"]
    sb3 = sb3_loop(a.game, player, min(info["generated_steps"], 3000))
    print(f"{a.game} generation with {player.name}, {a.envs} envs, torch threads {a.torch_threads}, agent steps/s "
          "(recorded steps; random phases not counted):")
    print(f"  raw emulator, no player              {raw:8.0f}")
    first = next(iter(ours.values()))
    for label, v in ours.items():
        used, wall = cpu[label]
        print(f"  generate, {label:22s} {v:8.0f}   = {v / first:.2f}x {next(iter(ours))}, {v / sb3:.2f}x the SB3 loop;"
              f" {used:.0f} CPU s in {wall:.0f} s, {used / wall:.2f} cores")
    print(f"  plain single-env SB3 loop + player   {sb3:8.0f}   = {sb3 / raw:.2f}x raw")
    print(f"  every run wrote the same manifest: {len(manifests) == 1}")
    lane = max(1, a.envs // 2)
    p, e = cores_together(a.game, player, lane)
    print(f"  the player ({lane} observations) and one emulator thread ({lane} games) at once: each runs at "
          f"{p:.2f}x and {e:.2f}x its speed alone, so two busy cores give {p + e:.2f}x one")
    print(f"  ({info['generated_steps']} steps in {info['summary']['trajectories']} trajectories per run)")


if __name__ == "__main__":
    main()
