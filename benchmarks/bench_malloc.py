"""Training steps with the commands' allocator thresholds against glibc's defaults, side by side.

    python benchmarks/bench_malloc.py [--rounds 3] [--steps 40] [--threads 1]

Each measurement is a fresh process (the thresholds are per process), running forward, backward
and Adam on one imitator at one batch size, one torch thread by default as the training lanes
run. The settings alternate round by round, so a change in the machine's load hits both alike.
Batch 32 is the imitators' batch; the CNN at batch 256 is the size of a PPO minibatch (the
player trainings). The input is a fixed random uint8 batch: the allocator sees the same buffer
sizes as on real frames. Prints the median ms per step of each, their ratio, and whether the
final losses are the same bits (they must be: only the allocator differs).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

from common import Timer

CASES = (("combined", 32), ("cnn", 32), ("cnn", 256))


def child(model: str, batch: int, steps: int, threads: int) -> None:
    from bc_lightning.malloc_tuning import tune_malloc

    tuned = tune_malloc()
    import torch

    from bc_lightning.models import MODELS

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    m = MODELS[model](n_actions=4, game="Breakout")
    opt = torch.optim.Adam(m.parameters(), lr=1e-4)
    g = torch.Generator().manual_seed(1)
    data = (torch.randint(0, 256, (batch, 4, 84, 84), dtype=torch.uint8, generator=g),
            torch.randint(0, 4, (batch,), generator=g))

    def step() -> float:
        loss, _, _ = m._losses(data)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return float(loss.detach())

    for _ in range(3):  # kernels and first allocations, outside the clock
        step()
    with Timer() as t:
        for _ in range(steps):
            loss = step()
    ms = t.s / steps * 1000
    print(json.dumps({"ms": ms, "loss": loss.hex(), "tuned": tuned}))


def measure(setting: str, model: str, batch: int, steps: int, threads: int) -> dict:
    env = dict(os.environ)
    env.pop("GLIBC_TUNABLES", None)
    if setting == "glibc":
        env["BC_LIGHTNING_MALLOC"] = "system"
    else:
        env.pop("BC_LIGHTNING_MALLOC", None)
    out = subprocess.run([sys.executable, __file__, "--child", model, str(batch), str(steps), str(threads)],
                         env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        model, batch, steps, threads = a.child
        child(model, int(batch), int(steps), int(threads))
        return
    for model, batch in CASES:
        runs: dict[str, list[dict]] = {"glibc": [], "tuned": []}
        for r in range(a.rounds):
            order = ("glibc", "tuned") if r % 2 == 0 else ("tuned", "glibc")
            for setting in order:
                runs[setting].append(measure(setting, model, batch, a.steps, a.threads))
        assert all(x["tuned"] for x in runs["tuned"]) and not any(x["tuned"] for x in runs["glibc"])
        g = statistics.median(x["ms"] for x in runs["glibc"])
        t = statistics.median(x["ms"] for x in runs["tuned"])
        same = len({x["loss"] for x in runs["glibc"] + runs["tuned"]}) == 1
        print(f"{model:9s} batch {batch:3d}: glibc defaults {g:7.1f} ms/step | tuned {t:7.1f} ms/step | "
              f"{g / t:.2f}x faster | losses identical: {same}")


if __name__ == "__main__":
    main()
