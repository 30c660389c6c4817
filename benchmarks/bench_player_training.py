"""PPO player training: fp32 against bf16-autocast updates, or in-process against worker-process
games, side by side in one run.

    python benchmarks/bench_player_training.py [--game Breakout] [--rounds 3] [--threads 1] [--untrained]
    python benchmarks/bench_player_training.py --compare envs    # subprocess_envs=false vs true

Each round builds the player command's PPO (``bc_lightning.players.ppo_training.build_ppo``, RL Zoo
Atari hyperparameters, 8 envs x 128 steps) once per variant, alternating, and times one rollout
and one update (4 epochs over the 1,024 steps). It prints the medians, the agent steps/s of a
whole rollout + update, and their ratio. It also checks what bf16 does to PPO's ratio: the
update's first ratio pi_new / pi_old is 1 in exact arithmetic, and here it is computed with the
bf16 features against the rollout's fp32 log-probabilities, on the same weights: those of the
game's shipped player (whose confident logits are where rounding shows), or fresh ones with
``--untrained``.
"""

from __future__ import annotations

import argparse
import statistics
from contextlib import nullcontext

import numpy as np
import torch
from common import Timer
from omegaconf import OmegaConf
from stable_baselines3.common.callbacks import BaseCallback

from bc_lightning.envs import make_sb3_vec_env
from bc_lightning.players.ppo_training import bf16_features, build_ppo
from bc_lightning.players.sb3_zip import read_sb3_zip
from bc_lightning.players.sources import EMBEDDED_DIR

PPO_CFG = OmegaConf.create({"n_envs": 8, "n_steps": 128, "n_epochs": 4, "batch_size": 256, "learning_rate": 2.5e-4,
                            "clip_range": 0.1, "vf_coef": 0.5, "ent_coef": 0.01})


class _Noop(BaseCallback):
    def _on_step(self) -> bool:
        return True


def one_round(game: str, precision: str, seed: int, trained: bool,
              subprocess: bool = False) -> tuple[float, float, np.ndarray]:
    """(rollout s, update s, |first-epoch ratio - 1| on the rollout) for a PPO from the shipped
    player's weights (float32 copies of them) or, if not ``trained``, fresh ones; its games in
    worker processes if ``subprocess``."""
    venv = make_sb3_vec_env(game, PPO_CFG.n_envs, seed, terminal_on_life_loss=True, clip_reward=True,
                            subprocess=subprocess)
    model = build_ppo(PPO_CFG, venv, seed, precision)
    if trained:
        weights = read_sb3_zip(EMBEDDED_DIR / f"{game}.zip").state_dict
        model.policy.load_state_dict({k: v.float() for k, v in weights.items()})
    model._setup_learn(10**6, None)
    cb = _Noop()
    cb.init_callback(model)
    with Timer() as t_roll:
        model.collect_rollouts(model.env, cb, model.rollout_buffer, n_rollout_steps=PPO_CFG.n_steps)
    buf = model.rollout_buffer
    obs = torch.as_tensor(buf.observations.reshape(-1, *buf.obs_shape))
    act = torch.as_tensor(buf.actions.reshape(-1)).long()
    old = torch.as_tensor(buf.log_probs.reshape(-1))
    with torch.no_grad(), (bf16_features(model.policy) if precision == "bf16" else nullcontext()):
        ratios = [torch.exp(model.policy.evaluate_actions(obs[i:i + PPO_CFG.batch_size],
                                                          act[i:i + PPO_CFG.batch_size])[1] - old[i:i + PPO_CFG.batch_size])
                  for i in range(0, len(act), PPO_CFG.batch_size)]
    with Timer() as t_upd:
        model.train()
    venv.close()
    return t_roll.s, t_upd.s, (torch.cat(ratios) - 1).abs().numpy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--game", default="Breakout")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--untrained", action="store_true", help="fresh weights instead of the shipped player's")
    ap.add_argument("--compare", choices=("precision", "envs"), default="precision",
                    help="precision: fp32 vs bf16 updates; envs: fp32, in-process vs worker-process games")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    # name -> (precision, subprocess); the first is the baseline of the printed ratio.
    variants = ({"fp32": ("fp32", False), "bf16": ("bf16", False)} if args.compare == "precision" else
                {"in-process": ("fp32", False), "subprocess_envs": ("fp32", True)})
    res: dict[str, list] = {name: [] for name in variants}
    for r in range(args.rounds):
        for name, (precision, subprocess) in variants.items():
            res[name].append(one_round(args.game, precision, seed=r, trained=not args.untrained,
                                       subprocess=subprocess))
    steps = PPO_CFG.n_envs * PPO_CFG.n_steps
    rate = {}
    print(f"{args.game}, {'fresh' if args.untrained else 'the shipped player' + chr(39) + 's'} weights, "
          f"{args.threads} torch thread(s), {args.rounds} rounds of {steps} agent steps, medians:")
    for name, rows in res.items():
        roll = statistics.median(x[0] for x in rows)
        upd = statistics.median(x[1] for x in rows)
        dev = np.concatenate([x[2] for x in rows])
        rate[name] = steps / (roll + upd)
        print(f"  {name}: rollout {roll:.2f} s, update {upd:.2f} s, {rate[name]:.0f} agent steps/s; "
              f"first-epoch |ratio - 1|: mean {dev.mean():.2e}, max {dev.max():.2e}, "
              f"{(dev > PPO_CFG.clip_range).mean():.1%} beyond the clip range {PPO_CFG.clip_range}")
    base, other = res
    same = {"precision": "the rollouts are the same fp32 code in both",
            "envs": "the updates are the same fp32 code in both"}[args.compare]
    print(f"{other} / {base}: {rate[other] / rate[base]:.2f}x the agent steps/s ({same})")


if __name__ == "__main__":
    main()
