"""Ship the Breakout ladder: snapshots of the seed-1 PPO run as embedded variants, each with a card.

    python results/players/make_breakout_ladder.py players_out/Breakout-s1

For each snapshot (50k, 100k, 200k, 400k, 600k agent steps) it writes, next to the default
player, ``bc_lightning/players/embedded/Breakout-ppo-s1-<N>k.zip`` (optimizer stripped) and its
card ``.json``: the run's training record, the snapshot's steps and wall-clock time since the
run started, and the card's scores, sticky-action score and action distribution, measured on the
same seeds as every card. Select one with ``player=embedded player.variant=ppo-s1-100k``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from bc_lightning.players.sources import EMBEDDED_DIR
from bc_lightning.players.train import evaluate_card, strip_optimizer

SNAPSHOTS = (50_000, 100_000, 200_000, 400_000, 600_000)


def main(run_dir: str) -> None:
    run = Path(run_dir)
    final = json.loads((run / "Breakout.json").read_text())
    history = [json.loads(x) for x in (run / "history.jsonl").read_text().splitlines() if x.strip()]
    started = time.mktime(time.strptime(history[0]["time"], "%Y-%m-%d %H:%M:%S"))
    for steps in SNAPSHOTS:
        ckpt = run / "checkpoints" / f"ppo_{steps}_steps.zip"
        variant = f"ppo-s1-{steps // 1000}k"
        dst = EMBEDDED_DIR / f"Breakout-{variant}.zip"
        strip_optimizer(ckpt, dst)
        card = {
            "game": "Breakout",
            "variant": variant,
            "algorithm": final["algorithm"],
            "hyperparameters": final["hyperparameters"],
            "steps": steps,
            # One uninterrupted segment: the snapshot's file time minus the run's start.
            "wall_time_s": round(ckpt.stat().st_mtime - started, 1),
            "seed": final["seed"],
            "command": final["command"],
            "snapshot_of": f"the run that made the {final['steps']:,}-step seed-{final['seed']} player "
                           f"(checkpoint {ckpt.name}; the lr and clip schedules decay over 600k steps)",
            "history": history,
            "torch": final["torch"],
            "file": dst.name,
            "file_bytes": dst.stat().st_size,
        }
        card.update(evaluate_card(dst, "Breakout", final["eval_episodes"], final["eval_seed"]))
        dst.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
        print(f"{variant}: {card['score_mean']:.1f} +- {card['score_std']:.1f} (sticky {card['sticky_score_mean']:.1f}, "
              f"random {card['random_score_mean']:.1f}), entropy {card['action_entropy_bits']:.2f} bits, "
              f"majority {card['majority_action']} {100 * card['majority_action_share']:.1f}%")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "players_out/Breakout-s1")
