"""The one evaluator: Algorithm 1 of the paper, batched, several imitators on the same episodes.

For each episode: take M random actions; then at every step ask the player and every imitator
for an action on the same observation, apply sticky actions (p = 0.25) to the *player's*
choice, and step, until the episode ends at the first life loss. An episode's accuracy is the
share of steps where the imitator's action equals the player's selected action; a condition's
figure is the mean over episodes +/- two standard errors.
"""

from __future__ import annotations

import csv
import logging
import time
import warnings
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bc_lightning.data.protocol import Protocol, rules_from_config
from bc_lightning.env_rules import PAPER_RULES, EnvRules
from bc_lightning.vector_env import make_vec_env
from bc_lightning.games import n_actions
from bc_lightning.players.player_interface import Player, act_keyed, check_player_fits, onehot_policy
from bc_lightning.players.score import entropy_bits
from bc_lightning.progress import progress
from bc_lightning.rollout import Episode, rollout

log = logging.getLogger(__name__)


class SeedOverlapError(ValueError):
    """Evaluation episodes would replay training trajectories."""


@dataclass(frozen=True)
class Condition:
    """A named start condition: ``episodes`` episodes cycling through ``conditions`` (as in
    :class:`~bc_lightning.data.protocol.Protocol`), seeds derived from ``seed``."""

    name: str
    episodes: int
    conditions: tuple[tuple[int, int], ...]
    seed: int
    rules: EnvRules = PAPER_RULES

    @classmethod
    def from_config(cls, cfg) -> Condition:
        return cls(
            name=str(cfg.name), episodes=int(cfg.episodes),
            conditions=tuple((int(c[0]), int(c[1])) for c in cfg.conditions), seed=int(cfg.seed),
            rules=rules_from_config(cfg),
        )

    def protocol(self) -> Protocol:
        return Protocol(trajectories=self.episodes, conditions=self.conditions, rules=self.rules, seed=self.seed)


def check_seeds(cond: Condition, training_seeds: Iterable[int], *, force: bool = False) -> None:
    """Refuse (or, with ``force``, warn loudly) when evaluation seeds overlap the training data's."""
    overlap = {s.seed for s in cond.protocol().specs()} & set(int(s) for s in training_seeds)
    if overlap:
        msg = (f"{len(overlap)} of the {cond.name} evaluation seeds are seeds of training trajectories "
               f"(e.g. {sorted(overlap)[:3]}): those episodes would replay training data. Pick another "
               f"eval seed (eval.{cond.name}.seed=...), or pass force=true to evaluate anyway.")
        if not force:
            raise SeedOverlapError(msg)
        warnings.warn(msg, stacklevel=2)
        log.warning(msg)


def imitator_noise(keys: np.ndarray, name: str, dim: int) -> np.ndarray:
    """The standard-normal noise of an imitator that samples, float32 (n_envs, dim).

    Row i derives from (episode seed, step) = ``keys[i]`` and the imitator's ``name`` only, so a
    prediction gets the same noise whatever the number of envs, the slot, the other imitators
    evaluated alongside, or the state of torch's global RNG (which is never touched). Idle slots
    (key -1) get zeros; their predictions are discarded.
    """
    tag = zlib.crc32(name.encode())
    out = np.zeros((len(keys), dim), np.float32)
    for i, (seed, step) in enumerate(keys.tolist()):
        if seed >= 0:
            out[i] = np.random.default_rng([seed, step, tag]).standard_normal(dim, dtype=np.float32)
    return out


def imitator_observer(model: torch.nn.Module, name: str = "imitator"):
    """Wrap an imitator as a rollout observer: one with ``predict_distribution`` (the three
    imitators) gives its actions and log-probabilities, anything else with ``predict_actions``
    its actions only.

    An imitator with a ``noise_dim`` (the VAEs sampling z) gets :func:`imitator_noise` for ``name``.
    """
    keyed = getattr(model, "observe_keyed", None)
    if keyed is not None:  # a player seen as an imitator: its own keyed draws
        return keyed
    dim = int(getattr(model, "noise_dim", 0))
    predict = getattr(model, "predict_distribution", None)

    def observe(obs: np.ndarray, keys: np.ndarray):
        x = torch.from_numpy(obs)
        args = (x, torch.from_numpy(imitator_noise(keys, name, dim))) if dim else (x,)
        if predict is not None:
            actions, logp = predict(*args)
            return actions.cpu().numpy(), logp.cpu().numpy()
        return model.predict_actions(*args).cpu().numpy()

    return observe


def ceiling_metrics(policy: np.ndarray, selected: np.ndarray, predicted: np.ndarray,
                    logq: np.ndarray | None) -> dict[str, float]:
    """One episode's agreement against the player's own distribution, each a mean over its L steps.

    ``policy`` float32 (L, A): the distribution the player drew each selected action int64 (L,)
    from; ``predicted`` int64 (L,): the imitator's actions; ``logq`` float32 (L, A): its
    log-probabilities, or ``None`` for an imitator without a distribution (then only the first two).

    * ``ceiling``: mean of max_a π(a|s_t), the most any imitator can agree on average;
    * ``expected_agreement``: mean of π(â_t|s_t), the accuracy's expectation given the states;
    * ``cross_entropy``: mean of -log q(a_t|s_t), a_t the selected action, in nats;
    * ``kl``: mean of KL(π(·|s_t) ‖ q(·|s_t)), in nats.
    """
    if not len(selected):
        return {}
    pi = policy.astype(np.float64)
    out = {"ceiling": float(pi.max(axis=1).mean()),
           "expected_agreement": float(pi[np.arange(len(predicted)), predicted].mean())}
    if logq is not None:
        lq = logq.astype(np.float64)
        out["cross_entropy"] = float(-lq[np.arange(len(selected)), selected].mean())
        with np.errstate(divide="ignore"):
            # 0 · log 0 = 0: actions the player never draws add nothing.
            terms = np.where(pi > 0, pi * (np.log(np.where(pi > 0, pi, 1.0)) - lq), 0.0)
        out["kl"] = float(terms.sum(axis=1).mean())
    return out


#: The per-episode ceiling metrics, in the order results.json and the CSV give them.
CEILING_KEYS = ("ceiling", "expected_agreement", "cross_entropy", "kl")


def mean_se2(values: Sequence[float]) -> tuple[float, float]:
    """Mean and two standard errors over episodes, NaNs (empty episodes) left out."""
    v = np.asarray(values, float)
    v = v[~np.isnan(v)]
    if not len(v):
        return float("nan"), float("nan")
    return float(v.mean()), float(2 * v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")


def evaluate(
    player: Player,
    imitators: Mapping[str, torch.nn.Module],
    game: str,
    cond: Condition,
    *,
    n_envs: int = 16,
    workers: int = 0,
    env_backend: str = "python",
    training_seeds: Iterable[int] = (),
    force: bool = False,
    driver: str = "player",
    full_games: int = 10,
) -> dict[str, dict]:
    """Run one condition for all imitators on the same episodes. Returns, per imitator name:

    ``mean``, ``se2``, ``episodes``, ``steps``, ``nonrepeated_mean``, ``player_score_mean``,
    ``wall_time_s``, ``per_episode`` (list of dicts) and ``confusion`` (n_actions x n_actions
    counts, rows = player's selected action, columns = imitator's).

    ``driver="imitator"`` (``eval.driver``): each imitator plays instead, see
    :func:`_evaluate_imitator_driven`.
    """
    if driver not in ("player", "imitator"):
        raise ValueError(f"eval.driver must be 'player' or 'imitator', got {driver!r}")
    if driver == "imitator":
        return _evaluate_imitator_driven(player, imitators, game, cond, full_games, n_envs=n_envs,
                                         workers=workers, env_backend=env_backend, training_seeds=training_seeds,
                                         force=force)
    na = n_actions(game)
    _check_fits(player, imitators, game, na)
    check_seeds(cond, training_seeds, force=force)
    # The VAE imitators predict from a sampled z: each gets its own noise from (episode seed,
    # step, name), so no run setting changes a number and training's RNG is left alone.
    env = make_vec_env(game, min(n_envs, cond.episodes), cond.protocol().rules, workers=workers, backend=env_backend)
    episodes: list[Episode] = []
    t0 = time.time()
    with progress(cond.episodes, f"Algorithm 1 {cond.name}", "episodes") as bar:
        def on_end(ep: Episode) -> None:
            episodes.append(ep)
            bar.advance(1, steps=len(ep))

        steps = rollout(env, player, cond.protocol().specs(), on_end,
                        observers={k: imitator_observer(m, k) for k, m in imitators.items()}, keep_frames=False)
    wall = time.time() - t0
    env.close()
    episodes.sort(key=lambda e: e.spec.index)
    baseline = majority_baseline(episodes, na)
    return {name: _imitator_summary(episodes, name, na, cond.name, steps, wall, baseline) for name in imitators}


def _imitator_summary(episodes: Sequence[Episode], name: str, na: int, condition: str, steps: int, wall: float,
                      baseline: dict) -> dict:
    """One imitator's figures over a condition's episodes (see :func:`evaluate`)."""
    rows = [_episode_row(ep, name, na) for ep in episodes]
    conf = np.zeros((na, na), np.int64)
    for ep in episodes:
        np.add.at(conf, (np.asarray(ep.selected, np.int64), np.asarray(ep.extras[name], np.int64)), 1)
    acc_mean, acc_se2 = mean_se2([r["accuracy"] for r in rows])
    return {
        "condition": condition,
        "mean": acc_mean,
        "se2": acc_se2,
        "episodes": len(rows),
        "steps": int(steps),
        "nonrepeated_mean": float(np.nanmean([r["nonrepeated_accuracy"] for r in rows])),
        "player_score_mean": float(np.mean([r["player_score"] for r in rows])),
        "wall_time_s": round(wall, 2),
        "steps_per_s": round(steps / wall, 1),
        **_ceiling_summary(rows, acc_mean),
        "per_episode": rows,
        "confusion": conf.tolist(),
        "majority_baseline": baseline,
    }


def _check_fits(player: Player, imitators: Mapping[str, torch.nn.Module], game: str, na: int) -> None:
    """The player and every imitator act on ``game``'s ``na`` actions."""
    check_player_fits(player, game, na)
    for name, m in imitators.items():
        got = int(getattr(m, "n_actions", getattr(getattr(m, "hparams", {}), "n_actions", na)))
        if got != na:
            raise ValueError(f"imitator {name!r} predicts {got} actions, but {game} has {na}.")


def _episode_row(ep: Episode, name: str, na: int) -> dict:
    """One episode's figures for imitator ``name``: accuracy, non-repeated accuracy, the player's
    score and the :func:`ceiling_metrics` (the player's distribution: recorded for a player that
    samples, one-hot on its choice for a greedy one)."""
    a = ep.arrays()
    hit = a[name] == a["selected"]
    nonrep = ~a["repeated"]
    policy = np.stack(ep.policy) if ep.policy else onehot_policy(a["selected"], na)
    logq = np.stack(ep.extra_logp[name]) if ep.extra_logp.get(name) else None
    return {
        "episode": ep.spec.index, "seed": ep.spec.seed, "random_actions": ep.spec.random_actions,
        "steps": len(ep), "accuracy": float(hit.mean()) if len(ep) else float("nan"),
        "nonrepeated_accuracy": float(hit[nonrep].mean()) if nonrep.any() else float("nan"),
        "player_score": float(a["reward"].sum()),
        **ceiling_metrics(policy, a["selected"], a[name], logq),
    }


def _ceiling_summary(rows: Sequence[dict], acc_mean: float) -> dict:
    """A condition's ceiling figures over its episodes (mean ± 2 SE each), and accuracy / ceiling."""
    out: dict = {}
    for key in CEILING_KEYS:
        if all(key in r for r in rows if r["steps"]):
            out[f"{key}_mean"], out[f"{key}_se2"] = mean_se2([r.get(key, float("nan")) for r in rows])
    if "ceiling_mean" in out:
        out["accuracy_over_ceiling"] = acc_mean / out["ceiling_mean"]
    return out


def majority_baseline(episodes: Sequence[Episode], n: int) -> dict:
    """What always predicting the player's most common action scores under Algorithm 1.

    The action is the player's most common selected action over these very episodes (so no
    constant predictor does better), and its accuracy is a mean over episodes (± 2 SE), like the
    imitators'. Also the player's action distribution here: its share per action and entropy in
    bits, which says how hard the player is to imitate.
    """
    counts = np.zeros(n, np.int64)
    for ep in episodes:
        counts += np.bincount(np.asarray(ep.selected, np.int64), minlength=n)
    m = int(counts.argmax())
    acc = np.array([np.mean(np.asarray(ep.selected) == m) for ep in episodes if len(ep)])
    p = counts / max(int(counts.sum()), 1)
    return {
        "action": m,
        "mean": float(acc.mean()) if len(acc) else float("nan"),
        "se2": float(2 * acc.std(ddof=1) / np.sqrt(len(acc))) if len(acc) > 1 else float("nan"),
        "player_action_share": [float(x) for x in p],
        "player_entropy_bits": entropy_bits(counts),
    }


def _evaluate_imitator_driven(player: Player, imitators: Mapping[str, torch.nn.Module], game: str,
                              cond: Condition, full_games: int, **run: Any) -> dict[str, dict]:
    """Algorithm 1 with the imitator at the controls (``eval.driver=imitator``).

    Each imitator plays the condition's episodes (same seeds and sticky draws as the player's,
    sticky actions on the imitator's choice) while the player acts on the very same
    observations without driving, so agreement is measured on the clone's own state
    distribution. Agreement is symmetric: this is :func:`evaluate` with the roles swapped, the
    confusion matrix transposed back (rows: the player's action). Returns :func:`evaluate`'s
    fields, with ``player_score_mean`` the player's own first-life score on the same seeds, plus
    ``driver`` and ``clone_score``: the clone's and the player's mean raw score to the first life
    loss (this condition's episodes) and over ``full_games`` full games (all lives, FIRE on each
    new life, no sticky actions and no random start, as on the player cards; seeds from the
    condition's seed).
    """
    from bc_lightning.players.score import score_player

    if "player" in imitators:
        raise ValueError("an imitator may not be named 'player' when the imitator drives: rename it")
    # ``run``: evaluate's n_envs, workers, env_backend, training_seeds and force, passed on unchanged.
    own = evaluate(player, {"player": PlayerAsImitator(player)}, game, cond, **run)["player"]
    scores = (lambda p: score_player(p, game, episodes=full_games, seed=cond.seed, max_steps=cond.rules.max_steps)
              if full_games else np.array([np.nan]))
    player_full = scores(player)
    out = {}
    for name, m in imitators.items():
        clone = ImitatorAsPlayer(m, name=name)
        res = evaluate(clone, {"player": PlayerAsImitator(player)}, game, cond, **run)["player"]
        clone_full = scores(clone)
        res["confusion"] = np.asarray(res["confusion"]).T.tolist()
        res.pop("majority_baseline")  # of the clone's own actions here: not the player's baseline
        res["clone_score"] = {
            "first_life_mean": res["player_score_mean"],
            "player_first_life_mean": own["player_score_mean"],
            "full_game_mean": float(np.mean(clone_full)),
            "full_game_std": float(np.std(clone_full)),
            "player_full_game_mean": float(np.mean(player_full)),
            "player_full_game_std": float(np.std(player_full)),
            "full_games": int(full_games),
        }
        res["driver"] = "imitator"
        res["player_score_mean"] = own["player_score_mean"]
        for r, o in zip(res["per_episode"], own["per_episode"], strict=True):
            r["clone_score"], r["player_score"] = r["player_score"], o["player_score"]
        out[name] = res
    return out


def write_per_episode_csv(path: Path, results: Mapping[str, dict]) -> None:
    """One row per (imitator, episode) for every condition in ``results[name][condition]``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["imitator", "condition", "episode", "seed", "random_actions", "steps", "accuracy",
                    "nonrepeated_accuracy", "player_score", *CEILING_KEYS])
        for name, conds in results.items():
            for cname, res in conds.items():
                for r in res["per_episode"]:
                    w.writerow([name, cname, r["episode"], r["seed"], r["random_actions"], r["steps"],
                                f"{r['accuracy']:.6f}", f"{r['nonrepeated_accuracy']:.6f}", r["player_score"],
                                *(f"{r[k]:.6f}" if k in r else "" for k in CEILING_KEYS)])


def confusion_figure(conf: np.ndarray, labels: list[str], title: str):
    """A matplotlib figure of a row-normalised confusion matrix (rows: player, cols: imitator)."""
    # A bare Figure, not pyplot: no global backend switch and no figure registry in a library.
    from matplotlib.figure import Figure

    conf = np.asarray(conf, float)
    norm = conf / np.maximum(conf.sum(1, keepdims=True), 1)
    fig = Figure(figsize=(1.0 + 0.6 * len(labels), 0.8 + 0.6 * len(labels)), dpi=100)
    ax = fig.subplots()
    ax.imshow(norm, vmin=0, vmax=1, cmap="Blues")
    ax.set_xticks(range(len(labels)), labels, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(labels)), labels, fontsize=7)
    ax.set_xlabel("imitator")
    ax.set_ylabel("player (selected)")
    ax.set_title(title, fontsize=8)
    for i in range(len(labels)):
        for j in range(len(labels)):
            if conf[i, j]:
                ax.text(j, i, f"{norm[i, j]:.2f}", ha="center", va="center", fontsize=6,
                        color="white" if norm[i, j] > 0.5 else "black")
    fig.tight_layout()
    return fig


def summary_row(res: dict) -> dict:
    """The fields that results.json keeps per condition (per-episode rows go to the CSV)."""
    return {k: v for k, v in res.items() if k != "per_episode"}


class ImitatorAsPlayer:
    """An imitator (anything with ``predict_actions``) at the controls, behind the Player interface."""

    def __init__(self, model, name: str = "imitator") -> None:
        self.model = model
        self.name = name
        self.identity = f"imitator-{name}"
        self.n_actions = int(getattr(model, "n_actions", None) or model.hparams["n_actions"])
        self._observe = imitator_observer(model, name)

    def act_at(self, obs: np.ndarray, keys: np.ndarray) -> np.ndarray:
        """uint8 (N, 4, 84, 84) and keys int64 (N, 2) -> int64 (N,). A VAE that samples z draws
        its noise from (episode seed, step, name), exactly as it does when it observes."""
        out = self._observe(np.ascontiguousarray(obs), keys)
        return np.asarray(out[0] if isinstance(out, tuple) else out, dtype=np.int64)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """uint8 (N, 4, 84, 84) -> int64 (N,), for a deterministic imitator only."""
        if getattr(self.model, "noise_dim", 0):
            raise ValueError(f"imitator {self.name!r} samples z: drive it with act_at(obs, keys), "
                             "which derives its noise from the episode and step")
        return self.act_at(obs, np.full((len(obs), 2), -1, np.int64))


class PlayerAsImitator:
    """Any Player seen as an imitator, for sanity checks (the player imitating itself scores 100%).

    As an observer it acts through :func:`act_keyed`, so a player that samples draws from the
    episode and step, as it does when it plays.
    """

    def __init__(self, player: Player) -> None:
        self.player = player
        self.n_actions = player.n_actions

    def observe_keyed(self, obs: np.ndarray, keys: np.ndarray) -> np.ndarray:
        return np.asarray(act_keyed(self.player, obs, keys), np.int64)

    def predict_actions(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.from_numpy(self.player.act(obs.numpy()))
