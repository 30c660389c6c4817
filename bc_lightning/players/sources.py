"""The three player sources: a local file, the Hugging Face Hub, or the players embedded in the package.

All three go through the one pickle-free loader (:func:`bc_lightning.players.loader.load_player`).
"""

from __future__ import annotations

import json
import logging
import os
import re
from pathlib import Path

from bc_lightning.field_checks import FieldValueError
from bc_lightning.games import check_game
from bc_lightning.players.player_interface import PlayerLoadError
from bc_lightning.players.loader import FilePlayer, load_player
from bc_lightning.players.play_mode import PlayMode
from bc_lightning.utils import not_a_file

log = logging.getLogger(__name__)

EMBEDDED_DIR = Path(__file__).resolve().parent / "embedded"


def check_player_kwargs(**kw) -> None:
    """The ranges of a player source's settings, before any file is read (the config schema
    calls it as each source's ``check_kwargs``): the play mode's, the pin's form, a file that exists."""
    PlayMode.from_args(kw.get("policy"), kw.get("temperature"), kw.get("epsilon"))
    pin = kw.get("sha256")
    if pin is not None and not re.fullmatch(r"[0-9a-fA-F]{64}", str(pin)):
        raise FieldValueError("sha256", pin, "the whole digest, 64 hex digits (sha256sum <file> prints it), or null "
                                             "for no pin")
    if "path" in kw:
        if not kw["path"]:
            raise FieldValueError("path", kw["path"], "<agent.zip>: player=file needs the path of an SB3 zip or "
                                                      "SB2 zoo .pkl")
        if why := not_a_file(str(kw["path"])):
            raise FieldValueError("path", kw["path"], f"an SB3 agent .zip or SB2 zoo .pkl file (it {why})")


def play_mode(policy: str | None, temperature: float | None, epsilon: float | None) -> PlayMode:
    """The :class:`PlayMode` of ``player.policy``/``temperature``/``epsilon``; a bad value is a
    :class:`PlayerLoadError` naming the key."""
    try:
        return PlayMode.from_args(policy, temperature, epsilon)
    except ValueError as e:
        raise PlayerLoadError(str(e)) from None


def load_file(path: str, game: str, trust_pickle: bool = False, sha256: str | None = None,
              policy: str = "greedy", temperature: float | None = None, epsilon: float | None = None) -> FilePlayer:
    """``player=file``: an SB3 zip (DQN, QR-DQN, PPO, A2C) or an SB2 RL Zoo DQN ``.pkl`` on disk."""
    play = play_mode(policy, temperature, epsilon)
    if not path:
        raise PlayerLoadError("player=file needs player.path=<path to an SB3 .zip or an SB2 zoo .pkl>.")
    return load_player(path, game, trust_pickle=trust_pickle, sha256=sha256, play=play)


def embedded_games() -> list[str]:
    """Games with an embedded (default-variant) player."""
    return sorted(p.stem for p in EMBEDDED_DIR.glob("*.zip") if "-" not in p.stem)


def embedded_variants(game: str) -> list[str]:
    """The embedded players of ``game``: ``default`` (``<Game>.zip``), then each ``<Game>-<variant>.zip``."""
    default = ["default"] if (EMBEDDED_DIR / f"{game}.zip").is_file() else []
    # Natural order: ppo-s1-50k before ppo-s1-100k.
    key = (lambda v: [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", v)])
    return default + sorted((p.stem[len(game) + 1:] for p in EMBEDDED_DIR.glob(f"{game}-*.zip")), key=key)


def embedded_path(game: str, variant: str | None = None) -> Path:
    """The file of an embedded player; its card is the same name with ``.json``."""
    return EMBEDDED_DIR / (f"{game}.zip" if variant in (None, "", "default") else f"{game}-{variant}.zip")


def load_embedded(game: str, variant: str | None = None, sha256: str | None = None, policy: str = "greedy",
                  temperature: float | None = None, epsilon: float | None = None) -> FilePlayer:
    """``player=embedded``: the players that ship inside the package; ``variant`` picks among a
    game's several (``player.variant=<name>``; null or ``default`` is ``<Game>.zip``)."""
    check_game(game)
    play = play_mode(policy, temperature, epsilon)
    path = embedded_path(game, variant)
    variants = embedded_variants(game)
    if variant not in (None, "", "default", *variants) or not path.is_file():  # only listed names: no paths
        if variants:
            raise PlayerLoadError(
                f"No embedded player variant {variant!r} for {game}; its variants are: {', '.join(variants)} "
                "(player.variant=<one of them>)."
            )
        raise PlayerLoadError(
            f"No embedded player for {game}; embedded players exist for {', '.join(embedded_games()) or 'no game'}. "
            f"Train one with `python -m bc_lightning.player game={game}` and pass it with "
            "player=file player.path=<zip>, or use player=hub where the network is reachable."
        )
    card = json.loads(path.with_suffix(".json").read_text())
    # The default variant keeps its historical name, embedded-ppo-<Game>: it is part of every dataset
    # manifest. A default trained otherwise (MsPacman's QR-DQN) is named by its card's algorithm.
    name = f"embedded-{card.get('algo', 'ppo')}-{game}" if path.stem == game else f"embedded-{path.stem}"
    player = load_player(path, game, sha256=sha256, name=name, source="embedded", play=play)
    # A player shipped below its skill test (--keep-failing) says so in every result made with it.
    if card.get("plays_its_game") is False:
        player.fails_skill_test = card.get("plays_its_game_note", "fails its card's skill test")
    return player


def hub_repo(game: str) -> tuple[str, str]:
    """The RL Zoo DQN agent's Hub repo and file name for ``game`` (the closest public stand-in)."""
    check_game(game)
    return f"sb3/dqn-{game}NoFrameskip-v4", f"dqn-{game}NoFrameskip-v4.zip"


def _revision(local: str) -> str | None:
    """The commit a file in huggingface_hub's cache belongs to: ``.../snapshots/<commit>/<file>``."""
    parts = Path(local).parts
    return parts[parts.index("snapshots") + 1] if "snapshots" in parts[:-1] else None


def _hub_reachable(timeout_s: float = 3.0) -> bool:
    """Whether a TCP connection to the Hub's endpoint opens within ``timeout_s``: one quick
    probe, so that an offline machine fails in seconds instead of after the client's retries."""
    import socket
    from urllib.parse import urlparse

    url = urlparse(os.environ.get("HF_ENDPOINT", "https://huggingface.co"))
    try:
        with socket.create_connection((url.hostname or "huggingface.co", url.port or 443), timeout=timeout_s):
            return True
    except OSError:
        return False


def load_hub(game: str, cache_dir: str | None = None, trust_pickle: bool = False,
             sha256: str | None = None, policy: str = "greedy", temperature: float | None = None,
             epsilon: float | None = None) -> FilePlayer:
    """``player=hub``: ``sb3/dqn-{Game}NoFrameskip-v4``, from the local cache when it is there.

    The closest public stand-in (SB3 RL Zoo DQN) for the paper's player, which was an SB2 zoo DQN
    trained further. The revision downloaded is recorded as ``player.revision``.
    """
    play = play_mode(policy, temperature, epsilon)
    repo_id, filename = hub_repo(game)
    # Only the players that exist for this game are offered.
    others = ("player=embedded (ships with the package) or " if game in embedded_games() else "") + \
        "player=file player.path=<a local SB3 .zip or SB2 zoo .pkl>"
    hint = f"Could not get {repo_id}/{filename} from the Hugging Face Hub (offline?). Use {others}"
    try:
        from huggingface_hub import hf_hub_download
    except ImportError as e:
        raise PlayerLoadError(f"{hint}; player=hub needs `pip install huggingface_hub`.") from e
    try:
        local = hf_hub_download(repo_id, filename, cache_dir=cache_dir, local_files_only=True)
    except Exception:  # noqa: BLE001 - not cached: try the network once, briefly
        if os.environ.get("HF_HUB_OFFLINE", "0") not in ("0", "", "false", "False"):
            raise PlayerLoadError(f"{hint}. HF_HUB_OFFLINE is set and the file is not cached.") from None
        if not _hub_reachable():  # offline: at once, not after the client's retries
            raise PlayerLoadError(f"{hint}. The Hub cannot be reached and the file is not cached.") from None
        try:
            local = hf_hub_download(repo_id, filename, cache_dir=cache_dir, etag_timeout=5)
        except Exception as e:
            raise PlayerLoadError(f"{hint}. Cause: {type(e).__name__}: {e}") from e
    revision = _revision(local)
    log.info("player=hub: %s at revision %s", repo_id, revision)
    return load_player(local, game, trust_pickle=trust_pickle, sha256=sha256, name=f"hub-{repo_id}",
                       source="hub", revision=revision, play=play)


# Each source's settings are checked by the config schema before the file is read.
load_file.check_kwargs = check_player_kwargs
load_embedded.check_kwargs = check_player_kwargs
load_hub.check_kwargs = check_player_kwargs
