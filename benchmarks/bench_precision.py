"""One training step of each imitator in fp32 against bf16 autocast, on this CPU, in one run.

    python benchmarks/bench_precision.py [--steps 6] [--threads 1] [--models combined,cnn]

A batch of 32 real Breakout stacks (the project's lockstep env, random starts) goes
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
from bc_lightning.env_rules import PAPER_RULES
from bc_lightning.vector_env import make_vec_env
from bc_lightning.models import MODELS


def real_batch(game: str = "Breakout", n: int = 32, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """(obs uint8 (n, 4, 84, 84), actions int64 (n,)): one random-action step of each of n slots of
    the project's lockstep env, with the protocol's rules and its own frame stacking."""
    env = make_vec_env(game, n, PAPER_RULES)
    for i in range(n):
        env.begin(i, seed + i, n_random=10 * i)  # slots at different points of the game
    env.wait()
    obs = env.obs.copy()
    acts = np.random.default_rng(seed).integers(0, env.n_actions, n)
    env.close()
    return torch.from_numpy(obs), torch.from_numpy(acts.astype(np.int64))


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
