"""Print the README's table of every embedded player, from the cards.

    python results/players/players_table.py
"""

from __future__ import annotations

import json
import math

from bc_lightning.players.sources import EMBEDDED_DIR, embedded_games, embedded_path, embedded_variants


def _hours(s: float) -> str:
    return f"{s / 60:.0f} min" if s < 5400 else f"{s / 3600:.1f} h"


def _sampling(card: dict) -> str:
    """The card's sampling-mode figures (`python -m bc_lightning.players.sampling_card`)."""
    s = card.get("sampling")
    if not s:
        return "—"
    boltzmann = "" if s["distribution"].startswith("its own") else " (Boltzmann over Q)"
    return (f"{s['score_mean']:.1f} ± {s['score_se']:.1f}, {s['action_entropy_bits']:.2f} bits, "
            f"{s['majority_action']} {100 * s['majority_action_share']:.1f}%{boltzmann}")


def main() -> None:
    print("| Game | Variant | Seed | Steps | Wall time (2 CPU cores, shared) | Score, 10 greedy full games, ± SE "
          "| Random player, same seeds | With sticky actions p = 0.25 | Entropy (bits) | Majority action "
          "| Sampling (T = 1): score ± SE, entropy, majority share "
          "| Weights | Plays its game (mean − 2 SE > random + 2 SE; floor) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    total = 0
    for game in embedded_games():
        for v in embedded_variants(game):
            path = embedded_path(game, v)
            c = json.loads(path.with_suffix(".json").read_text())
            total += path.stat().st_size
            n = c["eval_episodes"]
            se = (lambda s: s / math.sqrt(n))
            ok = c.get("plays_its_game")
            plays = "yes" if ok else (f"**no**: {c.get('plays_its_game_note', '')}" if ok is False else "—")
            print(f"| {game} | {v} | {c['seed']} | {c['steps']:,} | {_hours(c['wall_time_s'])} | "
                  f"{c['score_mean']:.1f} ± {se(c['score_std']):.1f} | {c['random_score_mean']:.1f} ± "
                  f"{se(c['random_score_std']):.1f} | {c['sticky_score_mean']:.1f} ± {se(c['sticky_score_std']):.1f} | "
                  f"{c['action_entropy_bits']:.2f} | {c['majority_action']} {100 * c['majority_action_share']:.1f}% | "
                  f"{_sampling(c)} | {c.get('weights_dtype', 'float32').replace('float', 'fp')} | {plays} |")
    print(f"\nAll {sum(len(embedded_variants(g)) for g in embedded_games())} embedded players take "
          f"{total / 2**20:.1f} MiB ({EMBEDDED_DIR.name}/, cards included: "
          f"{sum(p.stat().st_size for p in EMBEDDED_DIR.iterdir()) / 2**20:.1f} MiB).")


if __name__ == "__main__":
    main()
