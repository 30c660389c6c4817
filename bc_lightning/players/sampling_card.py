"""A player card's sampling-mode figures: the same full games, with the player sampling its actions.

``python -m bc_lightning.players.sampling_card`` adds them to every embedded player's card (the
``sampling`` block), in place and atomically; the weights are not touched. New cards get them from
:func:`~bc_lightning.players.ppo_training.evaluate_card`.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path

import numpy as np

from bc_lightning.games import action_labels
from bc_lightning.players.loader import load_player
from bc_lightning.players.play_mode import PlayMode
from bc_lightning.players.score import action_distribution, play_games
from bc_lightning.players.sources import EMBEDDED_DIR

log = logging.getLogger(__name__)


def sampling_scores(zip_path: Path, game: str, episodes: int, seed: int, temperature: float = 1.0) -> dict:
    """The player at ``player.policy=sample`` (``temperature``) on the card's full games and seeds:
    its scores (mean, std and SE over games, as the card's greedy ones), action entropy and majority
    share. An actor samples its own categorical distribution; a value network, Boltzmann over Q."""
    player = load_player(zip_path, game, play=PlayMode("sample", temperature=temperature))
    scores, counts = play_games(player, game, episodes=episodes, seed=seed)
    dist = action_distribution(counts, action_labels(game))
    return {
        "policy": "sample",
        "temperature": float(temperature),
        "distribution": "its own categorical distribution" if player.policy.net.score_kind == "logits"
        else "Boltzmann over Q (a value network has no distribution of its own)",
        "score_mean": float(scores.mean()),
        # As the card's greedy figures: the standard deviation over games, and SE = std / sqrt(n).
        "score_std": float(scores.std()),
        "score_se": float(scores.std() / math.sqrt(len(scores))),
        "scores": scores.tolist(),
        **dist,
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("cards", nargs="*", type=Path, help="card files (default: every embedded player's)")
    ap.add_argument("--temperature", type=float, default=1.0)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for card_p in args.cards or sorted(EMBEDDED_DIR.glob("*.json")):
        card = json.loads(card_p.read_text())
        block = sampling_scores(card_p.with_suffix(".zip"), card["game"], int(card["eval_episodes"]),
                                int(card["eval_seed"]), args.temperature)
        card["sampling"] = block
        tmp = card_p.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(card, indent=2) + "\n")
        tmp.replace(card_p)
        print(f"{card_p.name}: greedy {card['score_mean']:.1f}, sample {block['score_mean']:.1f} ± "
              f"{block['score_se']:.1f} (SE), entropy {block['action_entropy_bits']:.2f} bits, majority "
              f"{block['majority_action']} {100 * block['majority_action_share']:.1f}%")


if __name__ == "__main__":
    main()
