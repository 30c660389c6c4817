"""The one player-file loader: SB3 zips and SB2 zoo pickles, without running the file's code.

:func:`load_policy` detects the format from the file itself and returns a :class:`GreedyPolicy`
(any observation space; used for Atari players and for the classic-control zoo files alike).
:class:`FilePlayer` fits a policy to a game's observation stacks. Nothing is unpickled unless
the user opts in with ``trust_pickle=True``, which hands an SB3 zip to SB3's own loader.
"""

from __future__ import annotations

import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from bc_lightning.games import check_game, n_actions
from bc_lightning.players.play_mode import PlayMode, draw_actions, network_probs
from bc_lightning.players.player_interface import PlayerLoadError, PolicyStep, check_player_fits
from bc_lightning.utils import not_a_file, padded_rows, sha256_file

log = logging.getLogger(__name__)

OBS_CHW = (4, 84, 84)
OBS_HWC = (84, 84, 4)


@dataclass
class GreedyPolicy:
    """A loaded player network and the facts about it.

    Attributes:
        net: maps a tensor batch (N, *obs_shape) to int64 actions (N,); None when ``trusted``
            holds SB3's own policy instead.
        obs_shape: the observation space's shape, e.g. (4, 84, 84), (84, 84, 4) or (4,).
        obs_dtype: its dtype, e.g. "uint8".
        n_actions: size of the Discrete action space.
        algo: "dqn", "qrdqn", "ppo", "a2c" (SB3) or "sb2-dqn".
        format: "sb3-zip", "sb2-pkl" or "sb3-zip (pickle, trusted)".
        sha256: hex digest of the file.
        details: a short description of the layout that was recognised.
    """

    net: nn.Module | None
    obs_shape: tuple[int, ...]
    obs_dtype: str
    n_actions: int
    algo: str
    format: str
    sha256: str
    details: str = ""
    trusted: object = None  # an SB3 policy, only with trust_pickle

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """obs (N, *obs_shape) -> greedy actions int64 (N,)."""
        if self.trusted is not None:
            actions, _ = self.trusted.predict(obs, deterministic=True)
            return np.asarray(actions, dtype=np.int64).reshape(len(obs))
        return self.net(torch.as_tensor(obs)).numpy().astype(np.int64, copy=False)

    def scores(self, obs: np.ndarray) -> tuple[torch.Tensor, str]:
        """obs (N, *obs_shape) -> (scores float32 (N, A), their kind ``"logits"`` or ``"q"``), each
        row the same bits whatever the batch (:func:`~bc_lightning.players.play_mode.padded_rows`)."""
        if self.net is None:
            raise PlayerLoadError("a player loaded with player.trust_pickle=true plays greedy only: "
                                  "drop player.policy, or load the file without trust_pickle.")
        return padded_rows(self.net.scores, torch.as_tensor(obs)), self.net.score_kind


def check_sha256(path: Path, expected: str | None) -> str:
    """The file's sha256; with ``expected`` (player.sha256) a mismatch fails naming both."""
    digest = sha256_file(path)
    if expected:
        want = str(expected).strip().lower()
        if want != digest:
            raise PlayerLoadError(
                f"Player file {path} has sha256 {digest}, but player.sha256 pins {want}. "
                "Use the pinned file, or update player.sha256 if the new file is the one you mean."
            )
    return digest


def _trusted_sb3(path: Path, digest: str) -> GreedyPolicy:
    """SB3's own loader (unpickles): only with player.trust_pickle=true."""
    from stable_baselines3.common.save_util import load_from_zip_file

    # Old RL Zoo zips pickle schedules as lambdas that do not unpickle across Python versions.
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "exploration_schedule": lambda _: 0.0,
              "clip_range": lambda _: 0.0}
    log.warning("player.trust_pickle=true: unpickling %s with SB3's loader", path)
    try:
        data, params, _ = load_from_zip_file(path, custom_objects=custom, device="cpu")
        policy = data["policy_class"](data["observation_space"], data["action_space"], lr_schedule=lambda _: 0.0,
                                      **dict(data.get("policy_kwargs") or {}))
        policy.load_state_dict(params["policy"])
    except ModuleNotFoundError as e:
        raise PlayerLoadError(f"Player file {path} needs module {e.name!r} to be unpickled "
                              "(or load it without player.trust_pickle).") from e
    except Exception as e:  # noqa: BLE001
        raise PlayerLoadError(f"Player file {path} could not be loaded by SB3: {type(e).__name__}: {e}") from e
    policy.set_training_mode(False)
    obs, act = data["observation_space"], data["action_space"]
    if not hasattr(act, "n"):
        raise PlayerLoadError(f"Player file {path} has action space {act}; a player needs Discrete actions.")
    algo = getattr(data["policy_class"], "__module__", "?").split(".")[-2]
    return GreedyPolicy(None, tuple(obs.shape), str(obs.dtype), int(act.n), algo, "sb3-zip (pickle, trusted)",
                        digest, trusted=policy)


def load_policy(path: str | Path, *, trust_pickle: bool = False, sha256: str | None = None) -> GreedyPolicy:
    """Load a player file of any supported format; raises PlayerLoadError naming the file.

    * SB3 zip (DQN, QR-DQN, PPO, A2C; SB3 1.0 to 2.x): ``data`` read as JSON, ``policy.pth`` with
      ``torch.load(weights_only=True)``, the network rebuilt from the weights' keys and shapes.
    * SB2 RL Zoo DQN ``.pkl`` (the paper's player family): a restricted unpickler, then SB2's
      dueling DQN rebuilt in torch.
    """
    path = Path(path).expanduser()
    if why := not_a_file(path):
        raise PlayerLoadError(f"Player file {path}: {why}. Give player.path=<an SB3 .zip or SB2 zoo .pkl>.")
    digest = check_sha256(path, sha256)
    if zipfile.is_zipfile(path):
        if trust_pickle:
            return _trusted_sb3(path, digest)
        from bc_lightning.players.rebuild import rebuild_sb3
        from bc_lightning.players.sb3_zip import read_sb3_zip

        z = read_sb3_zip(path)
        net, algo = rebuild_sb3(z)
        return GreedyPolicy(net, z.observation_space.shape, z.observation_space.dtype, int(z.action_space.n), algo,
                            "sb3-zip", digest, details=f"SB3 {z.sb3_version}, {z.policy_module or '?'}")
    from bc_lightning.players.sb2_pickle import is_pickle, load_sb2_dqn

    if is_pickle(path):
        d = load_sb2_dqn(path)
        return GreedyPolicy(d.net, d.obs_shape, d.obs_dtype, d.n_actions, "sb2-dqn", "sb2-pkl", digest,
                            details=f"SB2 {d.policy}, dueling {d.layout}")
    raise PlayerLoadError(
        f"Player file {path} is neither a zip archive (SB3; truncated or corrupt?) nor a pickle (SB2 zoo .pkl)."
    )


class FilePlayer:
    """A loaded policy playing one game: uint8 stacks (N, 4, 84, 84), newest frame last.

    The policy may take (4, 84, 84) (SB3, channels first) or (84, 84, 4) (SB2, NHWC) stacks.
    """

    def __init__(self, policy: GreedyPolicy, game: str, path: Path, *, name: str | None = None,
                 source: str = "file", revision: str | None = None, play: PlayMode = PlayMode()) -> None:
        check_game(game)
        shape = tuple(policy.obs_shape)
        if shape not in (OBS_CHW, OBS_HWC):
            raise PlayerLoadError(
                f"Player file {path} expects observations of shape {shape}, but {game} gives stacks of "
                f"{OBS_CHW} (4 frames of 84x84). It was trained with other preprocessing."
            )
        self.policy = policy
        self._hwc = shape == OBS_HWC
        self.n_actions = policy.n_actions
        self.algo = policy.algo
        self.format = policy.format
        self.path = path
        if not play.greedy and policy.net is None:
            raise PlayerLoadError(f"player.policy={play.policy} needs the player's network, but {path} was loaded "
                                  "with player.trust_pickle=true (SB3's own policy, greedy only): drop trust_pickle.")
        self.play = play
        # The mode is part of the name (every label shows it) and of the identity (the dataset's folder).
        self.name = "-".join(filter(None, (name or path.stem, play.tag())))
        self.identity = play.identity(policy.sha256[:16])
        self.source, self.revision = source, revision
        self.fails_skill_test: str | None = None  # an embedded player's card note, when it ships below its floor
        check_player_fits(self, game, n_actions(game))

    def _layout(self, obs: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(obs.transpose(0, 2, 3, 1)) if self._hwc else obs

    def act(self, obs: np.ndarray) -> np.ndarray:
        """uint8 (N, 4, 84, 84) -> int64 (N,), greedy; a player that samples needs :meth:`act_at`."""
        if not self.play.greedy:
            raise ValueError(f"player {self.name!r} samples: call act_at(obs, keys), which draws from the "
                             "episode and step")
        return self.policy.act(self._layout(obs))

    def act_at(self, obs: np.ndarray, keys: np.ndarray) -> np.ndarray:
        """uint8 (N, 4, 84, 84) and keys int64 (N, 2) -> int64 (N,) in the player's mode."""
        return self.act_policy(obs, keys).actions

    def act_policy(self, obs: np.ndarray, keys: np.ndarray) -> PolicyStep:
        """The actions and, unless greedy, the distribution they were drawn from and the network's
        softmax (see :class:`~bc_lightning.players.player_interface.PolicyStep`)."""
        if self.play.greedy:  # the greedy forward pass, untouched: datasets keep their bytes
            return PolicyStep(self.policy.act(self._layout(obs)))
        scores, kind = self.policy.scores(self._layout(obs))
        pi = self.play.distribution(scores, kind).numpy()
        return PolicyStep(draw_actions(pi, keys), pi, network_probs(scores, kind).numpy())

    def record(self) -> dict:
        """What a run's results say about the player (provenance included)."""
        rec = {"name": self.name, "identity": self.identity, "source": self.source, "format": self.format,
               "algo": self.algo, "sha256": self.policy.sha256, "file": str(self.path.absolute())}
        if self.revision:
            rec["revision"] = self.revision
        if self.fails_skill_test:  # only then: older manifests stay byte-identical
            rec["fails_skill_test"] = self.fails_skill_test
        if not self.play.greedy:  # likewise
            rec["play"] = self.play.record()
        return rec


def load_player(path: str | Path, game: str, *, trust_pickle: bool = False, sha256: str | None = None,
                name: str | None = None, source: str = "file", revision: str | None = None,
                play: PlayMode = PlayMode()) -> FilePlayer:
    """:func:`load_policy` then :class:`FilePlayer` for ``game``, playing in mode ``play``."""
    path = Path(path).expanduser()
    policy = load_policy(path, trust_pickle=trust_pickle, sha256=sha256)
    return FilePlayer(policy, game, path, name=name, source=source, revision=revision, play=play)
