"""How well could anything tell these players apart? Identification by the players' own policies.

    python results/identify_breakout_modes/oracle.py outputs/identify/Breakout_modes_120x8

The clones of an identification run only approximate their players. This script scores the same
held-out trajectories (the run's ``identify.json`` names their datasets) with the players' true
action distributions instead: each network's softmax at T = 1 for a sampling player, and a one-hot
on its greedy action for a greedy one (log 0 = -inf wherever a trajectory leaves it). The highest
sum of log pi_k(a_t | s_t) over the selected actions names the player, as in ``identify``. With a
uniform prior this is the Bayes-optimal rule, so its accuracy bounds what any clone can reach on
these trajectories. It prints the accuracy against steps observed, the full-length confusion
between the players that are not always told apart, and, for each sampling player, how far its
policy is from the nearest other one on its own trajectories: the mean per step of
log pi_own(a_t | s_t) - log pi_other(a_t | s_t), an estimate of KL(pi_own || pi_other) in nats per
step. A clone whose own log-likelihood falls short of its player's by about that much (the
``identify.md`` gap) can no longer tell the two apart.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from hydra.utils import instantiate

from bc_lightning.data.store import DatasetReader
from bc_lightning.games import n_actions
from bc_lightning.identification.likelihood import FULL, identification, prefix_scores, selected_loglik
from bc_lightning.identification.roster import parse_roster
from bc_lightning.players.player_interface import act_policy, onehot_policy

LENGTHS = [1, 5, 10, 25, 50, 100]


def player_logp(player, stacks: np.ndarray) -> np.ndarray:
    """log pi(. | s_t), float64 (L, A), of a player in its own mode on uint8 (L, 4, 84, 84) stacks:
    the distribution it draws from, one-hot on its choice for a greedy player."""
    keys = np.zeros((len(stacks), 2), np.int64)  # no draw is used: only the distribution
    step = act_policy(player, stacks, keys)
    pi = onehot_policy(step.actions, player.n_actions) if step.policy is None else step.policy
    with np.errstate(divide="ignore"):
        return np.log(np.asarray(pi, np.float64))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path, help="the identify run folder (holds identify.json)")
    ap.add_argument("--torch-threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.torch_threads)
    result = json.loads((a.run / "identify.json").read_text())
    game, entries = result["game"], result["players"]
    # The run's own roster parser and player configs: every spec form and play mode, as identify loads them.
    roster = parse_roster([p["spec"] for p in entries], game, n_actions(game))
    players = [instantiate(e.config) for e in roster]
    scores: dict = {n: [] for n in [*LENGTHS, FULL]}
    truth = []
    margin = np.zeros((len(entries), len(entries)))  # summed log pi_j - log pi_k on player j's steps
    steps = np.zeros(len(entries))
    for j, p in enumerate(entries):
        reader = DatasetReader(Path(p["heldout_dataset"]).expanduser())
        for i in range(len(reader)):
            stacks = np.ascontiguousarray(reader.stacks(i))
            if not len(stacks):
                continue
            selected = reader.trajectory(i).labels["selected"].astype(np.int64)
            step_ll = [selected_loglik(player_logp(q, stacks), selected) for q in players]
            row = [prefix_scores(ll, LENGTHS) for ll in step_ll]
            margin[j] += [(step_ll[j] - ll).sum() for ll in step_ll]
            steps[j] += len(selected)
            for n in scores:
                scores[n].append([r[n] for r in row])
            truth.append(j)
    truth_a = np.asarray(truth)
    print(f"{game}, K = {len(entries)}, {len(truth)} held-out trajectories, scored by the players' own policies:")
    accuracy = {}
    for n in scores:
        # -inf against -inf (two greedy players a trajectory leaves) is a tie, never a win.
        s = np.nan_to_num(np.asarray(scores[n]), neginf=-1e300)
        accuracy[n], confusion = identification(s, truth_a)
    print("  " + "  ".join(f"{n}: {100 * accuracy[n]:.1f}%" for n in scores))
    names = [p["name"] for p in entries]
    unsure = [k for k in range(len(names)) if confusion[k, k] < confusion[k].sum()]
    print("  full-length confusion among the players not always named right (rows: true player):")
    for k in unsure:
        print(f"    {names[k]:24s} " + "  ".join(f"{names[c]} {confusion[k, c]:g}" for c in range(len(names))
                                              if confusion[k, c]))
    print("  each sampling player's nearest other sampling player, on its own held-out steps (nats per step):")
    sampling = [k for k, q in enumerate(players) if not q.play.greedy]
    for j in sampling:
        per_step = margin[j] / steps[j]
        k = min((k for k in sampling if k != j), key=lambda k: per_step[k])
        print(f"    {names[j]:24s} {names[k]:24s} {per_step[k]:.3f}")


if __name__ == "__main__":
    main()
