"""The greedy player's full-game score at every checkpoint of a player training.

The training log's curve is the *sampling* policy's score (PPO's training games); the player the
project ships is the *greedy* one, and the two can differ by far: MsPacman's sampling policy
scored about 550 at 1M steps while its greedy policy pressed NOOP on 98% of steps and scored 60.
This prints both, side by side, for every checkpoint of a run:

    python results/players/greedy_curve.py players_out/MsPacman MsPacman [--every 200000]

Each checkpoint is scored like a card (:func:`~bc_lightning.players.ppo_training.evaluate_card`:
10 greedy full games on the card seeds, with and without sticky actions). The scores are cached
in ``<run>/greedy_curve.jsonl``, one line per checkpoint, so a re-run only scores new
checkpoints. They are on the card's seeds, so picking a checkpoint by them would select on the
test seeds: the curve is for reading, and a snapshot to ship is chosen by its step count.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch

from bc_lightning.games import check_game
from bc_lightning.players.embed import training_curve
from bc_lightning.players.ppo_training import checkpoint_steps, evaluate_card, list_checkpoints


def _score(ckpt: Path, game: str, episodes: int, seed: int) -> dict:
    card = evaluate_card(ckpt, game, episodes, seed)
    return {k: card[k] for k in ("score_mean", "score_std", "sticky_score_mean", "random_score_mean",
                                 "majority_action", "majority_action_share", "action_entropy_bits")}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a player training's out_dir (holds checkpoints/ and train.log)")
    ap.add_argument("game")
    ap.add_argument("--every", type=int, default=100_000, help="score checkpoints at multiples of this step count")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=10_000, help="the cards' scoring seed")
    args = ap.parse_args(argv)
    check_game(args.game)
    torch.set_num_threads(1)
    cache_file = args.run / "greedy_curve.jsonl"
    cache = {}
    if cache_file.is_file():
        for line in cache_file.read_text().splitlines():
            rec = json.loads(line)
            cache[(rec["steps"], rec["episodes"], rec["seed"])] = rec
    ckpts = list_checkpoints(args.run / "checkpoints")
    sampling = dict((int(s), v) for s, v in training_curve(args.run))
    rows = []
    for ckpt in ckpts:
        steps = checkpoint_steps(ckpt)
        if steps % args.every:
            continue
        key = (steps, args.episodes, args.seed)
        if key not in cache:
            cache[key] = {"steps": steps, "episodes": args.episodes, "seed": args.seed,
                          **_score(ckpt, args.game, args.episodes, args.seed)}
            with cache_file.open("a") as f:  # one complete line per checkpoint: a kill loses at most the one being scored
                f.write(json.dumps(cache[key]) + "\n")
        rows.append(cache[key])
    print(f"{args.game}: greedy full-game score ({args.episodes} games, seed {args.seed}) beside the sampling "
          "policy's training score")
    print()
    print("| Steps | Greedy, ± SE | Greedy, sticky p = 0.25 | Sampling (training, last 100 games) | Random | Majority action | Entropy (bits) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        se = r["score_std"] / math.sqrt(r["episodes"])
        s = sampling.get(r["steps"])
        print(f"| {r['steps']:,} | {r['score_mean']:.1f} ± {se:.1f} | {r['sticky_score_mean']:.1f} | "
              f"{'' if s is None else f'{s:.1f}'} | {r['random_score_mean']:.1f} | "
              f"{r['majority_action']} {100 * r['majority_action_share']:.1f}% | {r['action_entropy_bits'] + 0.0:.2f} |")


if __name__ == "__main__":
    main()
