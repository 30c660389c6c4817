"""Players from SB3 zips: a local file (any SB3 or RL Zoo agent), the Hugging Face Hub, or the embedded ones."""

from __future__ import annotations

import logging
import os
import zipfile
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces

from bc_lightning.games import check_game, n_actions
from bc_lightning.players.base import PlayerLoadError, check_player_fits
from bc_lightning.utils import sha256_file

log = logging.getLogger(__name__)

EMBEDDED_DIR = Path(__file__).resolve().parent / "embedded"
OBS_CHW = (4, 84, 84)
OBS_HWC = (84, 84, 4)

# Old RL Zoo zips pickle schedules as lambdas that do not unpickle across Python versions;
# a player never needs them.
_CUSTOM_OBJECTS = {
    "learning_rate": 0.0,
    "lr_schedule": lambda _: 0.0,
    "exploration_schedule": lambda _: 0.0,
    "clip_range": lambda _: 0.0,
}


class SB3Player:
    """A greedy SB3 policy (DQN, QR-DQN, PPO, A2C, ...) loaded from its zip, on the CPU by default.

    Only the policy weights are read, so zips whose optimizer state was stripped load too.
    """

    def __init__(self, path: str | Path, game: str, *, device: str = "cpu", name: str | None = None) -> None:
        check_game(game)
        path = Path(path).expanduser()
        if not path.is_file():
            raise PlayerLoadError(f"Player file {path} does not exist. Give player.path=<an SB3 .zip>.")
        if not zipfile.is_zipfile(path):
            raise PlayerLoadError(f"Player file {path} is not a zip archive (truncated or corrupt?).")
        try:
            with zipfile.ZipFile(path) as zf:
                bad = zf.testzip()
                names = zf.namelist()
        except (zipfile.BadZipFile, OSError, EOFError) as e:
            raise PlayerLoadError(f"Player file {path} is corrupt: {e}") from e
        if bad is not None:
            raise PlayerLoadError(f"Player file {path} is corrupt: member {bad} fails its CRC check.")
        if "data" not in names or "policy.pth" not in names:
            raise PlayerLoadError(
                f"Player file {path} is not an SB3 model zip: it lacks 'data' or 'policy.pth' (has {names})."
            )
        from stable_baselines3.common.save_util import load_from_zip_file

        try:
            data, params, _ = load_from_zip_file(path, custom_objects=_CUSTOM_OBJECTS, device=device)
        except ModuleNotFoundError as e:
            raise PlayerLoadError(
                f"Player file {path} needs module {e.name!r}; for QR-DQN agents `pip install sb3-contrib`."
            ) from e
        except Exception as e:
            raise PlayerLoadError(f"Player file {path} could not be read as an SB3 model: {e}") from e

        obs_space = data["observation_space"]
        act_space = data["action_space"]
        expected = n_actions(game)
        if not isinstance(act_space, spaces.Discrete):
            raise PlayerLoadError(f"Player file {path} has action space {act_space}; {game} needs Discrete({expected}).")
        shape = tuple(obs_space.shape)
        if shape not in (OBS_CHW, OBS_HWC):
            raise PlayerLoadError(
                f"Player file {path} expects observations of shape {shape}, but {game} gives stacks of "
                f"{OBS_CHW} (4 frames of 84x84). It was trained with other preprocessing."
            )
        self._hwc = shape == OBS_HWC
        self.n_actions = int(act_space.n)
        self.name = name or path.stem
        self.path = path
        self.identity = sha256_file(path)[:16]
        # "stable_baselines3.ppo.policies" -> "ppo"; "sb3_contrib.qrdqn.policies" -> "qrdqn"
        self.algo = getattr(data["policy_class"], "__module__", "?").split(".")[-2]
        check_player_fits(self, game, expected)

        policy_class = data["policy_class"]
        kwargs = dict(data.get("policy_kwargs") or {})
        try:
            self.policy = policy_class(obs_space, act_space, lr_schedule=lambda _: 0.0, **kwargs)
            self.policy.load_state_dict(params["policy"])
        except Exception as e:
            raise PlayerLoadError(f"Player file {path}: policy weights do not fit {policy_class.__name__}: {e}") from e
        self.policy.to(device)
        self.policy.set_training_mode(False)

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """uint8 (N, 4, 84, 84) -> int64 (N,), greedy."""
        if self._hwc:
            obs = np.ascontiguousarray(obs.transpose(0, 2, 3, 1))
        actions, _ = self.policy.predict(obs, deterministic=True)
        return np.asarray(actions, dtype=np.int64).reshape(len(obs))


def load_file(path: str, game: str, device: str = "cpu") -> SB3Player:
    """``player=file``: any SB3 zip on disk."""
    if not path:
        raise PlayerLoadError("player=file needs player.path=<path to an SB3 .zip>.")
    return SB3Player(path, game, device=device)


def embedded_games() -> list[str]:
    return sorted(p.stem for p in EMBEDDED_DIR.glob("*.zip"))


def load_embedded(game: str, device: str = "cpu") -> SB3Player:
    """``player=embedded``: the players that ship inside the package."""
    check_game(game)
    path = EMBEDDED_DIR / f"{game}.zip"
    if not path.is_file():
        raise PlayerLoadError(
            f"No embedded player for {game}; embedded players exist for {', '.join(embedded_games()) or 'no game'}. "
            f"Train one with `python -m bc_lightning.player game={game}` and pass it with "
            "player=file player.path=<zip>, or use player=hub where the network is reachable."
        )
    return SB3Player(path, game, device=device, name=f"embedded-ppo-{game}")


def hub_repo(game: str) -> tuple[str, str]:
    """The RL Zoo DQN agent's Hub repo and file name for ``game``."""
    check_game(game)
    return f"sb3/dqn-{game}NoFrameskip-v4", f"dqn-{game}NoFrameskip-v4.zip"


def load_hub(game: str, cache_dir: str | None = None, device: str = "cpu") -> SB3Player:
    """``player=hub``: ``sb3/dqn-{Game}NoFrameskip-v4``, from the local cache when it is there."""
    repo_id, filename = hub_repo(game)
    hint = (
        f"Could not get {repo_id}/{filename} from the Hugging Face Hub (offline?). "
        "Use player=embedded (ships with the package) or player=file player.path=<local zip>"
    )
    try:
        from huggingface_hub import hf_hub_download
    except ImportError as e:
        raise PlayerLoadError(f"{hint}; player=hub needs `pip install huggingface_hub`.") from e
    try:
        local = hf_hub_download(repo_id, filename, cache_dir=cache_dir, local_files_only=True)
    except Exception:  # noqa: BLE001 - not cached: try the network once, briefly
        if os.environ.get("HF_HUB_OFFLINE", "0") not in ("0", "", "false", "False"):
            raise PlayerLoadError(f"{hint}. HF_HUB_OFFLINE is set and the file is not cached.") from None
        try:
            local = hf_hub_download(repo_id, filename, cache_dir=cache_dir, etag_timeout=5)
        except Exception as e:
            raise PlayerLoadError(f"{hint}. Cause: {type(e).__name__}: {e}") from e
    return SB3Player(local, game, device=device, name=f"hub-{repo_id}")
