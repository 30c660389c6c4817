"""One training step of each imitator in fp32 against bf16 autocast, on this CPU, in one run.

    python benchmarks/bench_precision.py [--steps 6] [--threads 1] [--models combined,cnn]

A batch of 32 real Breakout stacks (the project's environment factory, random actions) goes
through each model's own loss, backward and Adam step, with the two precisions interleaved step
by step so that a busy machine slows both alike. Prints ms per step and the bf16 / fp32 time
ratio, and whether the CPU lists bf16 units: below 1 bf16 is faster (CPUs with AMX or
AVX512-BF16), above 1 it is emulated and fp32 is the right choice (the CPU configs' default).
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np
import torch
from common import Timer

from bc_lightning.cpu_bf16 import cpu_has_bf16_units
from bc_lightning.envs import make_env
from bc_lightning.models import MODELS


def real_batch(game: str = "Breakout", n: int = 32, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """(obs uint8 (n, 4, 84, 84), actions int64 (n,)) from n random-action steps of the real game."""
    env = make_env(game)  # (84, 84, 1) frames; the last 4 make a stack, newest last
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    frames = [obs[..., 0]] * 4
    stacks, acts = [], []
    for _ in range(n):
        a = int(rng.integers(env.action_space.n))
        stacks.append(np.stack(frames[-4:]))
        acts.append(a)
        obs, _, term, trunc, _ = env.step(a)
        frames.append(obs[..., 0])
        if term or trunc:
            obs, _ = env.reset()
            frames = [obs[..., 0]] * 4
    env.close()
    return torch.from_numpy(np.stack(stacks)), torch.tensor(acts, dtype=torch.int64)


def step_ms(model, opt, batch, bf16: bool) -> float:
    with Timer() as t:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss = model._losses(batch)[0]
        loss.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)
    return 1000 * t.s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--models", default="combined,cnn")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    batch = real_batch()
    print(f"CPU bf16 units (amx_bf16/avx512_bf16): {cpu_has_bf16_units()}; torch threads {a.threads}; batch 32")
    print(f"{'model':10s} {'fp32 ms/step':>13s} {'bf16 ms/step':>13s} {'bf16 / fp32':>12s}")
    for name in a.models.split(","):
        model = MODELS[name](n_actions=4, game="Breakout")
        opt = torch.optim.Adam(model.parameters(), lr=1e-4)
        times = {False: [], True: []}
        for i in range(a.steps + 1):
            for bf16 in (False, True):
                ms = step_ms(model, opt, batch, bf16)
                if i:  # the first step of each warms up the allocator and kernels
                    times[bf16].append(ms)
        fp32, bf16 = statistics.median(times[False]), statistics.median(times[True])
        print(f"{name:10s} {fp32:13.1f} {bf16:13.1f} {bf16 / fp32:11.2f}x")


if __name__ == "__main__":
    main()
