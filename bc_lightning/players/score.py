"""Full-game scores of a player: all lives, unclipped reward, on the one environment factory."""

from __future__ import annotations

import numpy as np

from bc_lightning.env_rules import PAPER_RULES, EnvRules, sticky_action
from bc_lightning.envs import make_sb3_vec_env
from bc_lightning.players.player_interface import Player, act_keyed


def play_games(
    player: Player, game: str, *, episodes: int = 10, seed: int = 10_000, max_steps: int = PAPER_RULES.max_steps,
    sticky_p: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Play ``episodes`` full games in parallel; return their raw scores, float64 (episodes,), and
    the counts of the player's selected actions over all their steps, int64 (n_actions,).

    Lives are lost the way the player was trained on them (terminal on life loss, FIRE on each
    new life), and the full-game return is read from the Monitor inside the wrappers, so a greedy
    player that would never press FIRE cannot hang the game. A game that reaches ``max_steps``
    agent steps is scored by what it had earned so far.

    ``sticky_p`` applies the protocol's sticky actions as the environment factory does
    (:class:`bc_lightning.envs.AtariVecEnv`): with probability ``sticky_p`` the previous *taken*
    action is taken again, once a previous action exists; game ``i`` draws from its own generator
    seeded by ``(seed, i)``.
    """
    EnvRules(sticky_p=sticky_p, max_steps=max_steps)  # refuses a p outside [0, 1) or a cap below 1
    venv = make_sb3_vec_env(game, episodes, seed, terminal_on_life_loss=True, clip_reward=False)
    obs = venv.reset()
    scores = np.full(episodes, np.nan)
    partial = np.zeros(episodes)
    counts = np.zeros(player.n_actions, dtype=np.int64)
    rngs = [np.random.default_rng([seed, i]) for i in range(episodes)]
    prev = np.full(episodes, -1, dtype=np.int64)
    for t in range(max_steps):
        playing = np.isnan(scores)
        # Game i is seeded seed + i; a player that samples draws from (that seed, step) alone.
        keys = np.where(playing[:, None], np.stack([seed + np.arange(episodes), np.full(episodes, t)], 1), -1)
        selected = np.asarray(act_keyed(player, obs.transpose(0, 3, 1, 2), keys), dtype=np.int64)
        counts += np.bincount(selected[playing], minlength=player.n_actions)
        taken = selected.copy()
        if sticky_p > 0:  # the generators serve sticky actions only: none is drawn without them
            for i in np.flatnonzero(playing):
                taken[i] = sticky_action(int(selected[i]), int(prev[i]), rngs[i], sticky_p)[0]
        prev = taken
        obs, reward, _, infos = venv.step(np.where(playing, taken, 0))
        partial += reward
        for i, info in enumerate(infos):
            if np.isnan(scores[i]) and "episode" in info:
                scores[i] = info["episode"]["r"]
        if not np.isnan(scores).any():
            break
    venv.close()
    return np.where(np.isnan(scores), partial, scores), counts


def score_player(
    player: Player, game: str, *, episodes: int = 10, seed: int = 10_000, max_steps: int = PAPER_RULES.max_steps,
    sticky_p: float = 0.0,
) -> np.ndarray:
    """The raw full-game scores of :func:`play_games`, float64 (episodes,)."""
    return play_games(player, game, episodes=episodes, seed=seed, max_steps=max_steps, sticky_p=sticky_p)[0]


def entropy_bits(counts: np.ndarray) -> float:
    """Entropy in bits of the distribution given by action counts (any non-negative numbers)."""
    counts = np.asarray(counts, float)
    p = counts[counts > 0] / max(float(counts.sum()), 1e-300)
    # + 0.0: a player with one action sums -(1 * 0) = -0.0, which would print as "-0.00".
    return float(-(p * np.log2(p)).sum()) + 0.0


def action_distribution(counts: np.ndarray, labels: list[str]) -> dict:
    """Share of each action (by name), entropy in bits and the majority action's share."""
    p = counts / max(int(counts.sum()), 1)
    return {
        "action_share": {label: float(s) for label, s in zip(labels, p)},
        "action_entropy_bits": entropy_bits(counts),
        "majority_action": labels[int(p.argmax())],
        "majority_action_share": float(p.max()),
        "action_steps": int(counts.sum()),
    }
