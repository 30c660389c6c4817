"""Value-based players: SB3 DQN and sb3-contrib QR-DQN with the RL Zoo's Atari hyperparameters.

:func:`build_value_model` makes the model that ``python -m bc_lightning.player algo=dqn|qrdqn``
trains on the one environment factory; ``train_player`` (``ppo_training.py``) drives it, as it
drives PPO. Two things differ from PPO:

* **The replay buffer is not checkpointed** (1 GB per 35k stacked transitions). A resumed run
  therefore starts with an empty buffer and *refills* it: it acts with the checkpoint's network at
  the schedule's current epsilon, storing transitions without any gradient step, for
  ``refill_steps`` agent steps (``learning_starts`` when unset). The card's history records every
  refill.
* **The exploration schedule is absolute.** The zoo states epsilon's decay as a fraction of its
  10M-step budget; the config gives it in agent steps (``exploration_steps``), and the fraction of
  ``steps`` is derived here, so a 1M-step run explores exactly as the zoo's first 1M steps do.
"""

from __future__ import annotations

from stable_baselines3 import DQN
from stable_baselines3.common.vec_env import VecEnv

VALUE_ALGOS = ("dqn", "qrdqn")


class _Refilling:
    """Mixin for an off-policy SB3 algorithm: no gradient step while ``num_timesteps < refill_until``.

    The environment steps, epsilon-greedy actions, target updates and counters go on as usual, so
    the refill's steps count as training steps (they are real games played); only the updates
    wait until the buffer holds ``refill_until - resume_step`` fresh transitions.
    """

    refill_until: int = 0

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        if self.num_timesteps < self.refill_until:
            return None
        return super().train(gradient_steps, batch_size)


class RefillingDQN(_Refilling, DQN):
    """SB3 DQN that skips its updates during a resumed run's buffer refill."""


def _qrdqn_class() -> type:
    # sb3-contrib is a dependency of the test and zoo extras only; import it where it is used.
    from sb3_contrib import QRDQN

    class RefillingQRDQN(_Refilling, QRDQN):
        """sb3-contrib QR-DQN that skips its updates during a resumed run's buffer refill."""

    return RefillingQRDQN


def exploration_fraction(exploration_steps: int, steps: int) -> float:
    """SB3's ``exploration_fraction`` for a schedule that reaches its final epsilon after
    ``exploration_steps`` agent steps of a run scheduled for ``steps``."""
    return min(1.0, exploration_steps / steps)


def build_value_model(algo: str, hp, venv: VecEnv, seed: int, steps: int, device: str = "cpu"):
    """The DQN or QR-DQN of ``python -m bc_lightning.player algo=...``: the config block ``hp``
    (RL Zoo Atari hyperparameters, buffer size chosen for memory), on ``venv`` (obs (N, 84, 84, 4)
    uint8), seeded, on ``device``."""
    if algo not in VALUE_ALGOS:
        raise ValueError(f"algo={algo!r} is not value-based: use one of {', '.join(VALUE_ALGOS)}.")
    cls = RefillingDQN if algo == "dqn" else _qrdqn_class()
    optimize = bool(hp.optimize_memory_usage)
    kwargs = dict(
        learning_rate=float(hp.learning_rate),
        buffer_size=int(hp.buffer_size),
        learning_starts=int(hp.learning_starts),
        batch_size=int(hp.batch_size),
        gamma=float(hp.gamma),
        train_freq=int(hp.train_freq),
        gradient_steps=int(hp.gradient_steps),
        target_update_interval=int(hp.target_update_interval),
        exploration_fraction=exploration_fraction(int(hp.exploration_steps), steps),
        exploration_final_eps=float(hp.exploration_final_eps),
        optimize_memory_usage=optimize,
        # SB3's memory-optimized buffer stores each stack once and cannot tell a time limit from a
        # terminal; the zoo sets the same. A v4 game's 400k-frame limit is far beyond any of ours.
        replay_buffer_kwargs={"handle_timeout_termination": False} if optimize else None,
    )
    if algo == "dqn":
        kwargs["max_grad_norm"] = float(hp.max_grad_norm)
    else:
        kwargs["policy_kwargs"] = {"n_quantiles": int(hp.n_quantiles)}
    return cls("CnnPolicy", venv, seed=seed, device=device, verbose=0, **kwargs)


def finish_checkpoint_step(model) -> None:
    """Complete, after a resume, the step that a checkpoint interrupted.

    SB3 saves a checkpoint in the step's callback, *before* the algorithm's ``_on_step`` counts the
    call and, every ``target_update_interval`` steps, copies the online network into the target.
    Checkpoints fall on such steps (every 50k steps, the interval 10k or 1k), so the saved target is
    one copy behind and ``_n_calls`` one short. Uninterrupted, ``_n_calls`` is the env steps so far.
    """
    from stable_baselines3.common.utils import polyak_update

    model._n_calls = int(model.num_timesteps) // model.n_envs
    if model._n_calls % max(model.target_update_interval // model.n_envs, 1) == 0:
        online, target = (model.q_net, model.q_net_target) if hasattr(model, "q_net") else (
            model.quantile_net, model.quantile_net_target)
        polyak_update(online.parameters(), target.parameters(), model.tau)
        polyak_update(model.batch_norm_stats, model.batch_norm_stats_target, 1.0)


def refill_steps(hp) -> int:
    """Agent steps a resumed run plays before its first update: ``refill_steps``, else ``learning_starts``."""
    n = hp.get("refill_steps")
    return int(hp.learning_starts if n is None else n)
