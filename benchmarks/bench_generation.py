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
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch
from common import Timer, raw_emulator_steps_per_s
from stable_baselines3.common.env_util import make_atari_env
from stable_baselines3.common.vec_env import VecFrameStack

from bc_lightning.data.dataset_builder import ensure_dataset
from bc_lightning.data.protocol import Protocol
from bc_lightning.players import load_embedded


def sb3_loop(game: str, player, steps: int) -> float:
    venv = VecFrameStack(make_atari_env(f"{game}NoFrameskip-v4", n_envs=1, seed=0), 4)
    obs = venv.reset()
    with Timer() as t:
        for _ in range(steps):
            a = player.act(obs.transpose(0, 3, 1, 2))
            obs, _, _, _ = venv.step(a)
    return steps / t.s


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
    ours, manifests = {}, set()
    for backend, w, label in runs:
        with tempfile.TemporaryDirectory() as tmp:
            reader, info = ensure_dataset(a.game, player, Protocol(trajectories=a.trajectories), tmp, n_envs=a.envs,
                                          workers=w, env_backend=backend)
            manifests.add((Path(reader.root) / "manifest.json").read_bytes())
        ours[label] = info["generated_steps"] / info["wall_time_s"]
    sb3 = sb3_loop(a.game, player, min(info["generated_steps"], 3000))
    print(f"{a.game} generation with {player.name}, {a.envs} envs, torch threads {a.torch_threads}, agent steps/s "
          "(recorded steps; random phases not counted):")
    print(f"  raw emulator, no player              {raw:8.0f}")
    first = next(iter(ours.values()))
    for label, v in ours.items():
        print(f"  generate, {label:22s} {v:8.0f}   = {v / first:.2f}x {next(iter(ours))}, {v / sb3:.2f}x the SB3 loop")
    print(f"  plain single-env SB3 loop + player   {sb3:8.0f}   = {sb3 / raw:.2f}x raw")
    print(f"  every run wrote the same manifest: {len(manifests) == 1}")
    print(f"  ({info['generated_steps']} steps in {info['summary']['trajectories']} trajectories per run)")


if __name__ == "__main__":
    main()
