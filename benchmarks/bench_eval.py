"""Algorithm-1 evaluation steps/s against the raw emulator, in one run.

    python benchmarks/bench_eval.py [--game Breakout] [--episodes 32] [--envs 16] [--workers 0,2]

The player drives; three imitators (Combined VAE, CNN, Separate VAE, untrained: speed does not
depend on the weights) predict on every step in one batched forward pass each.
"""

from __future__ import annotations

import argparse

import torch
from common import raw_emulator_steps_per_s

from bc_lightning.evaluation.algorithm1 import Condition, evaluate
from bc_lightning.games import n_actions
from bc_lightning.models import MODELS
from bc_lightning.players import load_embedded


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--game", default="Breakout")
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--workers", default="0,2")
    a = ap.parse_args()
    torch.set_num_threads(2)
    player = load_embedded(a.game)
    raw = raw_emulator_steps_per_s(a.game)
    cond = Condition(name="interpolatory", episodes=a.episodes, conditions=((0, 4), (75, 1), (100, 1)), seed=1000001)
    for w in (int(x) for x in a.workers.split(",")):
        for names in (["cnn"], ["combined", "cnn", "separate"]):
            ims = {k: MODELS[k](n_actions=n_actions(a.game), game=a.game) for k in names}
            r = next(iter(evaluate(player, ims, a.game, cond, n_envs=a.envs, workers=w).values()))
            print(f"{a.game}: evaluation, {w} workers, {'+'.join(names):24s} {r['steps_per_s']:7.0f} steps/s "
                  f"= {r['steps_per_s'] / raw:.2f}x raw emulator ({raw:.0f}); {r['steps']} steps in {r['wall_time_s']:.0f} s")


if __name__ == "__main__":
    main()
