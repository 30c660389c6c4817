"""Train a player on the one environment factory: SB3 PPO (the default), or DQN / QR-DQN
(``algo=dqn|qrdqn``, :mod:`bc_lightning.players.value_training`), with RL Zoo Atari hyperparameters."""

from __future__ import annotations

import functools
import json
import logging
import resource
import shlex
import sys
import time
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from bc_lightning.cpu_bf16 import warn_if_bf16_is_slow
from bc_lightning.env_rules import PAPER_RULES
from bc_lightning.envs import make_sb3_vec_env
from bc_lightning.games import check_game, n_actions
from bc_lightning.players.player_interface import PlayerLoadError, RandomPlayer
from bc_lightning.players.loader import load_player
from bc_lightning.players.sampling_card import sampling_scores
from bc_lightning.players.sb3_zip import read_member_weights, read_sb3_zip
from bc_lightning.players.score import action_distribution, play_games, score_player
from bc_lightning.players.value_training import VALUE_ALGOS, build_value_model, finish_checkpoint_step, refill_steps

log = logging.getLogger(__name__)


def linear(initial: float):
    """RL Zoo's ``lin_x`` schedule: decays with SB3's progress, so it scales to any step budget."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


class _Progress(BaseCallback):
    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every
        self._next = every
        self._t0 = time.time()
        self._n0 = 0

    def _on_training_start(self) -> None:
        self._n0 = self.num_timesteps
        self._t0 = time.time()
        self._next = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            buf = [ep["r"] for ep in self.model.ep_info_buffer]
            fps = (self.num_timesteps - self._n0) / max(time.time() - self._t0, 1e-9)
            log.info(
                "steps %d  %.0f steps/s  mean full-game score (last %d games) %.2f  peak RSS %.0f MB",
                self.num_timesteps, fps, len(buf), float(np.mean(buf)) if buf else float("nan"), peak_rss_mb(),
            )
        return True


def resolve_device(device: str) -> str:
    """The torch device PPO trains on: ``auto`` is ``cuda`` where a CUDA GPU is visible, else ``cpu``.

    ``cuda`` without a visible GPU is refused earlier, by ``check_player_training``.
    """
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return device


@contextmanager
def bf16_features(policy) -> Iterator[None]:
    """Inside the block, ``policy``'s features extractor runs in bf16 autocast (on whatever device
    its input is) and returns float32 features, so the heads, log-probabilities and losses after it
    stay float32. The forward is swapped as an instance attribute: the state dict, and so every
    saved file, is unchanged."""
    fe = policy.features_extractor
    inner = fe.forward

    def autocast_forward(x: torch.Tensor) -> torch.Tensor:
        with torch.autocast(x.device.type, dtype=torch.bfloat16):
            return inner(x).float()

    fe.forward = autocast_forward
    try:
        yield
    finally:
        del fe.forward


class _PPO(PPO):
    """SB3's PPO, whose updates can run the CNN features in bf16 autocast (``precision=bf16``).

    Only the update's forward and backward through the features extractor are autocast
    (:func:`bf16_features`): on a CPU with AMX that halves the update's time, while a rollout's
    batch of ``n_envs`` observations gains nothing. The action and value heads, the
    log-probabilities, the ratio and the losses stay float32, and so do the weights and the
    optimizer: the checkpoints and the shipped file are what an fp32 training writes.
    ``benchmarks/bench_player_training.py`` measures both.
    """

    bf16_updates: bool = False

    def train(self) -> None:
        if not self.bf16_updates:
            return super().train()
        with bf16_features(self.policy):
            return super().train()


def build_ppo(ppo, venv, seed: int, precision: str = "fp32", device: str = "cpu") -> PPO:
    """The PPO of ``python -m bc_lightning.player``: RL Zoo Atari hyperparameters (``ppo``, the
    config's group), lin_ schedules over the run's steps, fp32 or bf16 updates, on ``device``
    (``cpu`` or ``cuda``; see :func:`resolve_device`)."""
    if precision not in ("fp32", "bf16"):
        raise ValueError(f"precision={precision!r} is invalid: use fp32 or bf16.")
    if device not in ("cpu", "cuda"):
        raise ValueError(f"device={device!r} is invalid: use cpu or cuda (or auto, resolved by resolve_device).")
    model = _PPO(
        "CnnPolicy",
        venv,
        n_steps=ppo.n_steps,
        n_epochs=ppo.n_epochs,
        batch_size=ppo.batch_size,
        learning_rate=linear(ppo.learning_rate),
        clip_range=linear(ppo.clip_range),
        vf_coef=ppo.vf_coef,
        ent_coef=ppo.ent_coef,
        seed=seed,
        device=device,
        verbose=0,
    )
    model.bf16_updates = precision == "bf16"
    return model


def strip_optimizer(src: Path, dst: Path) -> None:
    """Copy an SB3 zip without its optimizer state (about two thirds of a PPO file)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename != "policy.optimizer.pth":
                zout.writestr(item, zin.read(item.filename))


def _command() -> str:
    return " ".join(shlex.quote(a) for a in ["python", "-m", "bc_lightning.player", *sys.argv[1:]])


def read_history(path: Path) -> list[dict]:
    """A run's ``history.jsonl``: one dict per segment start, refill, checkpoint and end."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _append_jsonl(path: Path, record: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")


#: The card's name for each algorithm.
ALGORITHM_NAMES = {
    "ppo": "PPO (stable-baselines3, RL Zoo Atari hyperparameters)",
    "dqn": "DQN (stable-baselines3, RL Zoo Atari hyperparameters)",
    "qrdqn": "QR-DQN (sb3-contrib, RL Zoo Atari hyperparameters)",
}

#: Counters a checkpoint's ``data`` JSON carries and a resume restores. ``_n_calls`` times the
#: value-based target-network updates (every ``target_update_interval`` env steps).
COUNTERS = ("num_timesteps", "_n_updates", "_episode_num", "_n_calls")


def checkpoint_steps(path: Path) -> int:
    """The agent steps of a checkpoint: ``<algo>_<steps>_steps.zip``, as SB3's CheckpointCallback names it."""
    return int(path.stem.split("_")[1])


def list_checkpoints(ckpt_dir: Path) -> list[Path]:
    """A run's checkpoints (``<out_dir>/checkpoints``), in step order (one algorithm per run)."""
    return sorted(ckpt_dir.glob("*_*_steps.zip"), key=checkpoint_steps)


def checkpoint_path(ckpt_dir: Path, steps: int) -> Path:
    """The checkpoint of ``steps`` in ``ckpt_dir``, whatever the algorithm's prefix (the ``ppo_`` of
    older runs included); a path that does not exist when there is none."""
    found = [p for p in ckpt_dir.glob(f"*_{steps}_steps.zip") if checkpoint_steps(p) == steps]
    return found[0] if found else ckpt_dir / f"ppo_{steps}_steps.zip"


def peak_rss_mb() -> float:
    """This process's peak resident memory so far, in MB (Linux reports ru_maxrss in kB)."""
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def _latest_checkpoint(ckpt_dir: Path) -> Path | None:
    ckpts = list_checkpoints(ckpt_dir)
    return ckpts[-1] if ckpts else None


def load_checkpoint_weights(model, path: Path) -> None:
    """Resume ``model`` (built from the same config) from our checkpoint zip without unpickling it.

    The policy (for DQN / QR-DQN: online and target networks) and optimizer states load with
    ``torch.load(weights_only=True)`` and the counters come from the ``data`` JSON. The schedules
    (learning rate, clip range, epsilon) are the config's and are positioned by ``num_timesteps``
    against the run's ``steps``, as in the first segment.
    """
    z = read_sb3_zip(path)
    try:
        model.policy.load_state_dict(z.state_dict)
        if z.has_optimizer:
            model.policy.optimizer.load_state_dict(read_member_weights(path, "policy.optimizer.pth"))
        for key in COUNTERS:
            if hasattr(model, key):
                setattr(model, key, int(z.data.get(key, 0)))
        if "exploration_rate" in z.data and hasattr(model, "exploration_rate"):
            model.exploration_rate = float(z.data["exploration_rate"])
    except (RuntimeError, ValueError, KeyError, TypeError) as e:
        raise PlayerLoadError(f"Checkpoint {path} does not fit this configuration ({type(e).__name__}: {e}). "
                              "Resume with the command that started the training, or use a fresh out_dir.") from None


@functools.cache
def random_scores(game: str, episodes: int, seed: int) -> np.ndarray:
    """The random player's full-game scores float (episodes,) on the card seeds.

    They depend on nothing else, so they are played once per process: scoring every checkpoint
    of a run (``results/players/greedy_curve.py``) used to replay them each time. Read-only.
    """
    rand = score_player(RandomPlayer(n_actions(game), seed), game, episodes=episodes, seed=seed)
    rand.setflags(write=False)
    return rand


def evaluate_card(zip_path: Path, game: str, episodes: int, seed: int,
                  sticky_p: float = PAPER_RULES.sticky_p) -> dict:
    """Score the player and a random player on the same seeds (full games, raw reward), the
    player's action distribution over those games, and its score with the protocol's sticky
    actions (``sticky_p``, as the environment factory applies them) beside the score without."""
    from bc_lightning.games import action_labels

    player = load_player(zip_path, game)
    scores, counts = play_games(player, game, episodes=episodes, seed=seed)
    sticky = score_player(player, game, episodes=episodes, seed=seed, sticky_p=sticky_p)
    rand = random_scores(game, episodes, seed)
    return {
        "eval_episodes": episodes,
        "eval_seed": seed,
        "score_mean": float(scores.mean()),
        "score_std": float(scores.std()),
        "scores": scores.tolist(),
        "random_score_mean": float(rand.mean()),
        "random_score_std": float(rand.std()),
        "sticky_p": float(sticky_p),
        "sticky_score_mean": float(sticky.mean()),
        "sticky_score_std": float(sticky.std()),
        "sticky_scores": sticky.tolist(),
        **action_distribution(counts, action_labels(game)),
        "sampling": sampling_scores(zip_path, game, episodes, seed),
    }


class _StopAt(BaseCallback):
    """Ends the segment at ``stop_at`` steps. The schedules keep decaying over ``steps``: SB3's
    progress is counted against the full budget, which only stopping early (not a smaller
    ``total_timesteps``) leaves untouched."""

    def __init__(self, stop_at: int) -> None:
        super().__init__()
        self.stop_at = stop_at

    def _on_step(self) -> bool:
        return self.num_timesteps < self.stop_at


class _WallClock(BaseCallback):
    """The run's wall time over all its segments: ``prior`` seconds before this one started at
    ``t0``. Keeps ``wall_time_s.txt`` current, at most every 10 s (an off-policy rollout is 4 steps)."""

    def __init__(self, wall_file: Path, prior: float, t0: float) -> None:
        super().__init__()
        self.wall_file, self.prior, self.t0 = wall_file, prior, t0
        self._last = 0.0

    def seconds(self) -> float:
        return self.prior + time.time() - self.t0

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        now = time.time()
        if now - self._last >= 10.0:
            self._last = now
            self.wall_file.write_text(str(self.seconds()))


class _RecordedCheckpoint(CheckpointCallback):
    """SB3's checkpoints, each also noted in the history with the run's wall time so far, so a
    snapshot shipped later (a ladder rung, a player cut at 1M steps) states its cost."""

    def __init__(self, save_freq: int, save_path: str, name_prefix: str, history_file: Path, clock: _WallClock) -> None:
        super().__init__(save_freq, save_path, name_prefix=name_prefix)
        self.history_file, self.clock = history_file, clock

    def _on_step(self) -> bool:
        saving = self.n_calls % self.save_freq == 0
        ok = super()._on_step()
        if saving:
            _append_jsonl(self.history_file, {"event": "checkpoint", "steps": int(self.num_timesteps),
                                              "time": time.strftime("%Y-%m-%d %H:%M:%S"),
                                              "wall_time_s": round(self.clock.seconds(), 1)})
        return ok


def train_player(cfg) -> dict:
    """Train (or resume, or only evaluate) a PPO player; write ``{game}.zip`` and ``{game}.json``.

    Returns the card.
    """
    game = check_game(cfg.game.name)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.torch_threads:
        torch.set_num_threads(int(cfg.torch_threads))
    if cfg.evaluate_only:
        return _evaluate_only(cfg, game, out)
    device = resolve_device(str(cfg.get("device", "cpu")))
    warn_if_bf16_is_slow(str(cfg.precision), "precision", on_cpu=device == "cpu", fp32="fp32")
    algo = str(cfg.get("algo", "ppo"))
    hp = cfg[algo]
    ckpt_dir = out / "checkpoints"
    resume = _latest_checkpoint(ckpt_dir)
    stop_at = int(cfg.stop_at) if cfg.get("stop_at") is not None and int(cfg.stop_at) < int(cfg.steps) else None

    def stopped(steps: int, **extra) -> dict:
        return {"game": game, "steps": steps, "stopped_at": stop_at, "schedule_steps": int(cfg.steps),
                "snapshot": str(ckpt_dir / f"{algo}_{stop_at}_steps.zip"), **extra}

    if stop_at is not None and resume is not None and checkpoint_steps(resume) >= stop_at:
        log.info("already at %d steps (stop_at=%d): nothing to train", checkpoint_steps(resume), stop_at)
        return stopped(checkpoint_steps(resume))
    # Worker processes (subprocess_envs) give the same games as in-process envs: each env is seeded
    # alone, so only the wall time changes (tests/test_players.py compares the two).
    venv = make_sb3_vec_env(game, hp.n_envs, cfg.seed, terminal_on_life_loss=True, clip_reward=True,
                            subprocess=bool(cfg.get("subprocess_envs", False)))
    t0 = time.time()
    wall_file = out / "wall_time_s.txt"
    if algo == "ppo":
        model = build_ppo(hp, venv, int(cfg.seed), str(cfg.get("precision", "fp32")), device)
    else:
        model = build_value_model(algo, hp, venv, int(cfg.seed), int(cfg.steps), device)
    prior_wall = 0.0
    if resume is not None:
        log.info("resuming from %s", resume)
        load_checkpoint_weights(model, resume)
        prior_wall = float(wall_file.read_text()) if wall_file.is_file() else 0.0
    clock = _WallClock(wall_file, prior_wall, t0)
    history_file = out / "history.jsonl"
    _start_segment(model, history_file, device, algo, hp, resumed=resume is not None)
    remaining = int(cfg.steps) - model.num_timesteps
    if remaining > 0:
        checkpoints = _RecordedCheckpoint(max(cfg.checkpoint_every // hp.n_envs, 1), str(ckpt_dir), algo, history_file,
                                          clock)
        model.learn(total_timesteps=remaining, reset_num_timesteps=resume is None,
                    callback=[checkpoints, _Progress(cfg.log_every), clock,
                              *([_StopAt(stop_at)] if stop_at is not None else [])])
    wall = clock.seconds()
    venv.close()
    _append_jsonl(history_file, {"event": "end", "steps": int(model.num_timesteps),
                                 "time": time.strftime("%Y-%m-%d %H:%M:%S"), "wall_time_s": round(time.time() - t0, 1),
                                 "peak_rss_mb": peak_rss_mb()})
    if stop_at is not None:
        # Not finished: no final zip (its presence means done). The checkpoint is the snapshot.
        snap = ckpt_dir / f"{algo}_{stop_at}_steps.zip"
        wall_file.write_text(str(wall))
        log.info("stopped at %d of %d steps; snapshot %s (ship it with python -m bc_lightning.players.embed %s %s "
                 "--steps %d; the same command without stop_at resumes)", model.num_timesteps, int(cfg.steps), snap,
                 out, game, stop_at)
        return stopped(int(model.num_timesteps), wall_time_s=round(wall, 1))
    return _finish_player(cfg, game, out, model, algo, hp, device, wall, history_file)


def _evaluate_only(cfg, game: str, out: Path) -> dict:
    """``evaluate_only=true``: score a player zip (the run's own by default) on the card's games;
    ``write_card=true`` updates the run's card with the figures."""
    final_zip, card_path = out / f"{game}.zip", out / f"{game}.json"
    zip_path = Path(cfg.evaluate_path) if cfg.get("evaluate_path") else final_zip
    card = json.loads(card_path.read_text()) if card_path.is_file() and zip_path == final_zip else {"game": game}
    card.update(evaluate_card(zip_path, game, cfg.eval_episodes, cfg.eval_seed))
    log.info("evaluated %s: %.2f +- %.2f (random %.2f; with sticky actions %.2f)", zip_path, card["score_mean"],
             card["score_std"], card["random_score_mean"], card["sticky_score_mean"])
    if cfg.get("write_card") and zip_path == final_zip:
        tmp = card_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(card, indent=2) + "\n")
        tmp.replace(card_path)
    return card


def _start_segment(model, history_file: Path, device: str, algo: str, hp, *, resumed: bool) -> None:
    """Note the segment's start in the history; a resumed value-based run first refills its buffer."""
    # Each invocation (first run or resume) is one training segment; the card lists them all, so
    # a player trained over several sessions says exactly how it was made. A killed segment leaves
    # its "start" line without an "end" line; its steps are in the checkpoints.
    _append_jsonl(history_file, {"event": "start", "command": _command(), "steps": int(model.num_timesteps),
                                 "time": time.strftime("%Y-%m-%d %H:%M:%S"), "device": device, "algo": algo})
    if algo in VALUE_ALGOS and resumed:
        # The replay buffer is not checkpointed: play refill_steps with the resumed network before
        # the first update, and say so in the history.
        finish_checkpoint_step(model)
        model.refill_until = int(model.num_timesteps) + refill_steps(hp)
        _append_jsonl(history_file, {"event": "refill", "from_steps": int(model.num_timesteps),
                                     "to_steps": model.refill_until,
                                     "exploration_rate": round(float(model.exploration_rate), 6),
                                     "note": "replay buffer refilled by the resumed network; no update until to_steps"})
        log.info("refilling the replay buffer for %d steps before the first update", refill_steps(hp))


_CARD_NOTES = {
    "ppo": ("Optimizer state stripped; load with bc_lightning (player=file or player=embedded). "
            "Train another player with the same command, e.g. `python -m bc_lightning.player game=MsPacman "
            "steps=10000000 subprocess_envs=true` on a GPU machine (device=auto uses it), or on a CPU at about "
            "1.6 h per 1M steps per core with fp32 updates."),
    "value": ("Optimizer state and replay buffer not shipped; the target network is in the file, the greedy "
              "player uses the online network. Load with bc_lightning (player=file or player=embedded). Each "
              "resumed segment refilled the replay buffer before its first update (the history's refill events)."),
}


def _finish_player(cfg, game: str, out: Path, model, algo: str, hp, device: str, wall: float,
                   history_file: Path) -> dict:
    """Save the finished player without its optimizer, score it and write its card."""
    final_zip, card_path = out / f"{game}.zip", out / f"{game}.json"
    full = out / f"{game}_with_optimizer.zip"
    model.save(full)
    strip_optimizer(full, final_zip)
    history = read_history(history_file)
    card = {
        "game": game,
        "algorithm": ALGORITHM_NAMES[algo],
        "algo": algo,
        "hyperparameters": {k: hp[k] for k in hp},
        "steps": int(model.num_timesteps),
        "wall_time_s": round(wall, 1),
        "seed": int(cfg.seed),
        "training_precision": str(cfg.get("precision", "fp32")),
        # The last segment's device; each segment's is in the history's "start" events.
        "training_device": device,
        # The largest peak resident memory of any segment (a value-based run's is mostly its buffer).
        "peak_rss_mb": max((e.get("peak_rss_mb", 0.0) for e in history), default=None),
        "command": _command(),
        "history": history,
        "torch": torch.__version__,
        "file": final_zip.name,
        "file_bytes": final_zip.stat().st_size,
        "notes": _CARD_NOTES["ppo" if algo == "ppo" else "value"],
    }
    card.update(evaluate_card(final_zip, game, cfg.eval_episodes, cfg.eval_seed))
    card_path.write_text(json.dumps(card, indent=2))
    log.info("wrote %s and %s: score %.2f +- %.2f (random %.2f)", final_zip, card_path, card["score_mean"],
             card["score_std"], card["random_score_mean"])
    return card
