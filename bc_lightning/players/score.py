"""Full-game scores of a player: all lives, unclipped reward, on the one environment factory."""

from __future__ import annotations

import numpy as np

from bc_lightning.envs import make_sb3_vec_env
from bc_lightning.players.base import Player


def score_player(
    player: Player, game: str, *, episodes: int = 10, seed: int = 10_000, max_steps: int = 27_000
) -> np.ndarray:
    """Play ``episodes`` full games in parallel and return their raw scores, float64 (episodes,).

    Lives are lost the way the player was trained on them (terminal on life loss, FIRE on each
    new life), and the full-game return is read from the Monitor inside the wrappers, so a greedy
    player that would never press FIRE cannot hang the game. A game that reaches ``max_steps``
    agent steps is scored by what it had earned so far.
    """
    venv = make_sb3_vec_env(game, episodes, seed, terminal_on_life_loss=True, clip_reward=False)
    obs = venv.reset()
    scores = np.full(episodes, np.nan)
    partial = np.zeros(episodes)
    for _ in range(max_steps):
        actions = player.act(obs.transpose(0, 3, 1, 2))
        actions = np.where(np.isnan(scores), actions, 0)
        obs, reward, _, infos = venv.step(actions)
        partial += reward
        for i, info in enumerate(infos):
            if np.isnan(scores[i]) and "episode" in info:
                scores[i] = info["episode"]["r"]
        if not np.isnan(scores).any():
            break
    venv.close()
    return np.where(np.isnan(scores), partial, scores)
