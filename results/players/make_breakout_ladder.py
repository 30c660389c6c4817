"""Ship the Breakout ladder: snapshots of the seed-1 PPO run as embedded variants, each with a card.

    python results/players/make_breakout_ladder.py players_out/Breakout-s1

For each snapshot (50k, 100k, 200k, 400k, 600k agent steps) it writes, next to the default
player, ``bc_lightning/players/embedded/Breakout-ppo-s1-<N>k.zip`` (fp16 where that changes no
action on the protocol's first 10,000 observations; optimizer stripped) and its card ``.json``
(:mod:`bc_lightning.players.embed`). Select one with ``player=embedded player.variant=ppo-s1-100k``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from bc_lightning.players.embed import main as embed

SNAPSHOTS = (50_000, 100_000, 200_000, 400_000, 600_000)

if __name__ == "__main__":
    run = Path(sys.argv[1] if len(sys.argv) > 1 else "players_out/Breakout-s1")
    for steps in SNAPSHOTS:
        # A rung may sit at random level (the 50k snapshot does): it ships labelled so.
        embed([str(run), "Breakout", "--steps", str(steps), "--variant", f"ppo-s1-{steps // 1000}k", "--keep-failing"])
