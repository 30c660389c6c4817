"""Ship a trained player inside the package: its weights (fp16 where that changes no action) and its card.

    python -m bc_lightning.players.embed players_out/SpaceInvaders SpaceInvaders            # final zip
    python -m bc_lightning.players.embed players_out/Enduro Enduro --steps 1000000          # a checkpoint
    python -m bc_lightning.players.embed players_out/Breakout-s1 Breakout --steps 50000 --variant ppo-s1-50k

The card holds the run's training record (hyperparameters, seed, command, every segment), the
snapshot's steps and wall time, and what :func:`~bc_lightning.players.ppo_training.evaluate_card` measures
on the shipped file itself: full-game scores beside a random player's on the same seeds, the
score with sticky actions, and the action distribution.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import time
from pathlib import Path

import torch
import yaml

from bc_lightning.games import check_game
from bc_lightning.players.half_precision import fp16_check, halve_weights, rewrite_policy
from bc_lightning.players.loader import load_player
from bc_lightning.players.sources import embedded_path
from bc_lightning.players.ppo_training import (ALGORITHM_NAMES, checkpoint_path, checkpoint_steps, evaluate_card,
                                               list_checkpoints, read_history)

log = logging.getLogger(__name__)


#: The issue's floors: a default player's full-game mean must reach these (about 2-5x random),
#: and its mean - 2 SE must exceed the random player's mean + 2 SE on the same seeds.
FLOORS = {"BeamRider": 700, "Enduro": 50, "MsPacman": 700, "Qbert": 600, "Seaquest": 300, "SpaceInvaders": 300}


def passes(card: dict) -> tuple[bool, str]:
    """Whether a card's player clearly plays its game: above random by 2 SE each, and at its floor."""
    n = card["eval_episodes"]
    lo = card["score_mean"] - 2 * card["score_std"] / n ** 0.5
    hi_random = card["random_score_mean"] + 2 * card["random_score_std"] / n ** 0.5
    floor = FLOORS.get(card["game"])
    why = []
    if lo <= hi_random:
        why.append(f"mean - 2 SE {lo:.1f} <= random mean + 2 SE {hi_random:.1f}")
    if floor is not None and card["score_mean"] < floor:
        why.append(f"mean {card['score_mean']:.1f} < floor {floor}")
    return not why, "; ".join(why) or "passes"


def training_curve(run: Path) -> list[list[float]]:
    """[[steps, mean full-game score of the last games]] from the run's train.log, in step order
    (a resumed segment repeats the steps it redid; the last value for each step is kept)."""
    curve: dict[int, float] = {}
    log_file = run / "train.log"
    if log_file.is_file():
        for line in log_file.read_text().splitlines():
            m = re.search(r"steps (\d+) .*mean full-game score \(last \d+ games\) (-?[\d.]+|nan)", line)
            if m and m.group(2) != "nan":
                curve[int(m.group(1))] = float(m.group(2))
    return [[k, curve[k]] for k in sorted(curve)]


def peak_rss_to(run: Path, history: list[dict], steps: int | None) -> float | None:
    """The training's peak resident memory (MB) up to ``steps`` (None: the whole run): from the
    segments' end events and the train.log lines (``steps N ... peak RSS M MB``), so that a
    segment that was killed, and so wrote no end event, still counts."""
    peaks = [float(e["peak_rss_mb"]) for e in history
             if e.get("peak_rss_mb") and (steps is None or e.get("steps", 0) <= steps)]
    log_file = run / "train.log"
    if log_file.is_file():
        for line in log_file.read_text().splitlines():
            m = re.search(r"steps (\d+) .*peak RSS (\d+) MB", line)
            if m and (steps is None or int(m.group(1)) <= steps):
                peaks.append(float(m.group(2)))
    return max(peaks) if peaks else None


def snapshot_wall_time(history: list[dict], steps: int, ckpt: Path) -> tuple[float, str]:
    """Wall time the run had spent when it saved the checkpoint of ``steps``, and how it was found.

    Runs record it with each checkpoint. For a checkpoint saved before they did, it is rebuilt from
    the segments: each earlier segment counts up to its end (or, if it was killed, up to its last
    checkpoint), and the checkpoint's own segment up to the file's time.
    """
    for e in history:
        if e["event"] == "checkpoint" and e["steps"] == steps:
            return float(e["wall_time_s"]), "recorded with the checkpoint"
    stamp = ckpt.stat().st_mtime
    starts = [(time.mktime(time.strptime(e["time"], "%Y-%m-%d %H:%M:%S")), i) for i, e in enumerate(history)
              if e["event"] == "start"]
    total = 0.0
    for k, (t_start, i) in enumerate(starts):
        t_next = starts[k + 1][0] if k + 1 < len(starts) else float("inf")
        if stamp < t_next:
            return total + stamp - t_start, "rebuilt from the segments' start times and the checkpoint's file time"
        seg = history[i + 1:starts[k + 1][1]]
        ends = [e for e in seg if e["event"] == "end"]
        if ends:
            total += float(ends[-1]["wall_time_s"])
        else:  # killed: its last checkpoint is the last work that counts
            last = max((p.stat().st_mtime for p in list_checkpoints(ckpt.parent)
                        if t_start <= p.stat().st_mtime < t_next), default=t_start)
            total += last - t_start
    raise ValueError(f"{ckpt} predates the run's first segment")


def run_card(run: Path, game: str, steps: int | None) -> tuple[Path, dict]:
    """The source zip (final, or the checkpoint of ``steps``) and the card fields from the run."""
    history = read_history(run / "history.jsonl")
    cfg = yaml.safe_load((run / "logs" / ".hydra" / "config.yaml").read_text())
    algo = cfg.get("algo", "ppo")  # runs from before algo= were PPO
    card = {
        "game": game,
        "algorithm": ALGORITHM_NAMES[algo],
        "algo": algo,
        "hyperparameters": cfg[algo],
        "seed": int(cfg["seed"]),
        "training_precision": cfg.get("precision", "fp32"),  # of the PPO updates (bf16: autocast CNN)
        "training_device": next((e.get("device") for e in reversed(history) if e["event"] == "start"), None),
        "peak_rss_mb": peak_rss_to(run, history, steps),
        "command": history[0]["command"],
        "history": history,
        "training_curve": training_curve(run),
        "training_curve_note": "mean full-game score of the last (up to 100) training games, clipped-reward "
                               "training, raw score, every log_every steps",
    }
    final = run / f"{game}.json"
    if steps is None:
        src = run / f"{game}.zip"
        done = json.loads(final.read_text())
        card.update(steps=done["steps"], wall_time_s=done["wall_time_s"], torch=done["torch"])
        return src, card
    src = checkpoint_path(run / "checkpoints", steps)
    if not src.is_file():
        have = [checkpoint_steps(p) for p in list_checkpoints(run / "checkpoints")]
        raise SystemExit(f"No checkpoint of {steps} steps in {run}/checkpoints; it has {have}.")
    card["training_curve"] = [p for p in card["training_curve"] if p[0] <= steps]
    wall, how = snapshot_wall_time(history, steps, src)

    card.update(steps=steps, wall_time_s=round(wall, 1), wall_time_note=how, torch=torch.__version__,
                snapshot_of=f"checkpoint {src.name} of a run scheduled for {int(cfg['steps']):,} steps "
                            + ("(its lr and clip schedules decay over that many)" if algo == "ppo" else
                               f"(its epsilon reaches {cfg[algo]['exploration_final_eps']} after "
                               f"{min(int(cfg[algo]['exploration_steps']), int(cfg['steps'])):,} steps)"))
    return src, card


def playing_copy(src: Path, dst: Path) -> int:
    """Copy the SB3 zip ``src`` to ``dst`` with only what a greedy player uses: no optimizer state,
    and for a value-based player no target network (``*_target.*``). Returns the tensors dropped."""
    dropped = 0

    def drop_target(state: dict) -> dict:
        nonlocal dropped
        keep = {k: v for k, v in state.items() if "_target." not in k}
        dropped = len(state) - len(keep)
        return keep

    rewrite_policy(src, dst, drop_target)
    return dropped


def ship(src: Path, game: str, card: dict, *, variant: str | None = None, episodes: int = 10,
         seed: int = 10_000, fp16: bool = True, keep_failing: bool = False) -> dict:
    """Write ``src`` as the embedded player ``game``/``variant``, in fp16 when its greedy actions
    equal the fp32 weights' on the protocol's first 10,000+ observations, with its card."""
    check_game(game)
    dst = embedded_path(game, variant)
    tmp32, tmp16 = dst.with_suffix(".fp32.tmp"), dst.with_suffix(".fp16.tmp")
    dropped = playing_copy(src, tmp32)
    if dropped:
        card["not_shipped"] = (f"the target network ({dropped} tensors): a greedy player never uses it, and it "
                               "is half a value-based file; SB3's own loader (trust_pickle) needs it to resume training")
    chosen = tmp32
    if fp16:
        halve_weights(tmp32, tmp16)
        check = fp16_check(load_player(tmp32, game), load_player(tmp16, game), game)
        card["fp16_check"] = check
        if check["agreeing"] == check["observations"]:
            chosen = tmp16
        else:
            log.warning("fp16 changes %d of %d actions: %s ships in fp32",
                        check["observations"] - check["agreeing"], check["observations"], dst.name)
    card["weights_dtype"] = "float16" if chosen is tmp16 else "float32"
    # The file is scored where it is; only a player that ships, with its card written, appears
    # under its embedded name (the zip first, then the card, each by an atomic rename).
    other = tmp32 if chosen is tmp16 else tmp16
    other.unlink(missing_ok=True)
    try:
        if variant not in (None, "", "default"):
            card["variant"] = variant
        card.update(file=dst.name, file_bytes=chosen.stat().st_size)
        card.update(evaluate_card(chosen, game, episodes, seed))
        ok, why = passes(card)
        card["plays_its_game"] = ok
        if not ok:
            card["plays_its_game_note"] = why
            if not keep_failing:
                raise SystemExit(f"{game} {variant or 'default'} does not ship: {why}. Train it further, or pass "
                                 "--keep-failing to ship it labelled as failing.")
        tmp = dst.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(card, indent=2) + "\n")
        chosen.replace(dst)
        tmp.replace(dst.with_suffix(".json"))
    finally:
        chosen.unlink(missing_ok=True)
    return card


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", type=Path, help="the player run's out_dir (players_out/<Game>)")
    ap.add_argument("game")
    ap.add_argument("--steps", type=int, default=None, help="ship the checkpoint of this many steps (default: the final zip)")
    ap.add_argument("--variant", default=None, help="ship as <Game>-<variant>.zip (default: the game's default player)")
    ap.add_argument("--fp32", action="store_true", help="keep fp32 weights")
    ap.add_argument("--keep-failing", action="store_true",
                    help="ship a player below its floor or at random level, labelled so in its card")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    src, card = run_card(args.run_dir, args.game, args.steps)
    card = ship(src, args.game, card, variant=args.variant, fp16=not args.fp32, keep_failing=args.keep_failing)
    chk = card.get("fp16_check", {})
    print(f"{card['file']}: {card['steps']:,} steps, {card['wall_time_s'] / 3600:.2f} h, "
          f"{card['score_mean']:.1f} +- {card['score_std']:.1f} (random {card['random_score_mean']:.1f}, "
          f"sticky {card['sticky_score_mean']:.1f}), entropy {card['action_entropy_bits']:.2f} bits, majority "
          f"{card['majority_action']} {100 * card['majority_action_share']:.1f}%, {card['weights_dtype']} "
          f"({chk.get('agreeing', '-')}/{chk.get('observations', '-')} actions equal), {card['file_bytes'] / 1e6:.1f} MB, "
          f"{'plays its game' if card['plays_its_game'] else 'FAILS: ' + card['plays_its_game_note']}")


if __name__ == "__main__":
    main()
