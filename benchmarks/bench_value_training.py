"""Player training: QR-DQN (and DQN) agent steps/s beside PPO's, side by side in one run.

    python benchmarks/bench_value_training.py [--game MsPacman] [--rounds 3] [--threads 1] [--steps 2048]

Each round builds each algorithm exactly as ``python -m bc_lightning.player algo=...`` does (the
config's RL Zoo blocks, with a 10k-transition buffer so that memory does not enter the timing), and
times ``learn`` over ``--steps`` agent steps after a warm-up that fills what each one needs before
its steady state: PPO's first rollout and update, a value-based algorithm's ``learning_starts``
(set to 1,000 here, so that every timed step carries its share of updates: a batch of 32 every
4 steps through the online and target networks). The algorithms alternate within each round, so
a load on the machine falls on all of them. It prints the medians and each one's ratio to PPO.
"""

from __future__ import annotations

import argparse
import statistics

import torch
from common import Timer
from hydra import compose, initialize_config_dir

from bc_lightning import conf_dir
from bc_lightning.envs import make_sb3_vec_env
from bc_lightning.players.ppo_training import build_ppo
from bc_lightning.players.value_training import build_value_model


def player_config(game: str):
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        return compose("train_player", overrides=[f"game={game}", "qrdqn.buffer_size=10000", "dqn.buffer_size=10000",
                                                  "qrdqn.learning_starts=1000", "dqn.learning_starts=1000"])


def one_round(algo: str, cfg, seed: int, steps: int) -> float:
    """Agent steps/s of ``algo``'s steady state over ``steps`` agent steps."""
    hp = cfg[algo]
    venv = make_sb3_vec_env(cfg.game.name, hp.n_envs, seed, terminal_on_life_loss=True, clip_reward=True)
    if algo == "ppo":
        model = build_ppo(hp, venv, seed)
        warm = hp.n_envs * hp.n_steps
    else:
        model = build_value_model(algo, hp, venv, seed, 10**6)
        warm = int(hp.learning_starts) + 100
    model.learn(warm)
    with Timer() as t:
        model.learn(steps, reset_num_timesteps=False)
    venv.close()
    return steps / t.s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--game", default="MsPacman")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=2048, help="timed agent steps per algorithm and round")
    ap.add_argument("--algos", default="ppo,qrdqn,dqn")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg = player_config(args.game)
    algos = args.algos.split(",")
    rates: dict[str, list[float]] = {a: [] for a in algos}
    for r in range(args.rounds):
        for a in algos:
            rates[a].append(one_round(a, cfg, seed=r, steps=args.steps))
    med = {a: statistics.median(v) for a, v in rates.items()}
    print(f"{args.game}, {args.threads} torch thread(s), {args.rounds} rounds of {args.steps} agent steps, medians:")
    for a in algos:
        extra = f" ({med[a] / med['ppo']:.2f}x PPO)" if "ppo" in med and a != "ppo" else ""
        print(f"  {a}: {med[a]:.0f} agent steps/s{extra}; rounds {', '.join(f'{x:.0f}' for x in rates[a])}")
    if "ppo" in med:
        for a in algos:
            if a != "ppo":
                print(f"{a}: {1e6 / med[a] / 3600:.2f} h per 1M agent steps ({1e6 / med['ppo'] / 3600:.2f} h for PPO)")


if __name__ == "__main__":
    main()
