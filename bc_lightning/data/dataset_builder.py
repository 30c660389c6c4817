"""Generate (or resume, or reuse) a dataset of trajectories played by a player."""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import time
from contextlib import contextmanager
from pathlib import Path

import ale_py
import numpy as np
from omegaconf import DictConfig

from bc_lightning.data.protocol import Protocol
from bc_lightning.data.store import (
    FORMAT_VERSION,
    DatasetError,
    DatasetReader,
    atomic_write_json,
    check_trajectory_files,
    committed_records,
    traj_paths,
    write_trajectory,
)
from bc_lightning.vector_env import make_vec_env
from bc_lightning.games import check_game, n_actions
from bc_lightning.players.player_interface import Player, check_player_fits
from bc_lightning.progress import progress
from bc_lightning.rollout import rollout

log = logging.getLogger(__name__)


def dataset_name(game: str, player: Player, protocol: Protocol) -> str:
    """Folder name from game, player identity and protocol, so no other player or protocol reuses it."""
    return f"{game}-{player.identity[:12]}-{protocol.digest()}"


_READ_ONLY = {errno.EACCES, errno.EPERM, errno.EROFS}


@contextmanager
def dataset_lock(root: Path):
    """Hold ``root/.lock`` exclusively; yields False, holding nothing, where ``root`` is read-only.

    The lock file is opened without truncation and never through a symbolic link, so it can
    never damage another file.
    """
    lock_p = root / ".lock"
    fd = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock_p, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise DatasetError(f"{lock_p} is a symbolic link; a dataset's lock must be its own file. "
                               f"Remove it (rm {lock_p}) and rerun.") from None
        if e.errno not in _READ_ONLY:
            raise
        # Read-only storage: a complete dataset can still be read, and nothing can be written.
        log.info("%s is not writable (%s): reading without a lock", root, e.strerror)
    if fd is None:
        yield False
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            # Another process (another DDP rank, another sweep job) is generating the same data.
            log.info("waiting for another process that is generating %s", root)
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield True
    finally:
        os.close(fd)


def _manifest(game: str, player: Player, protocol: Protocol, records: list[dict]) -> dict:
    who = {"name": player.name, "identity": player.identity, "n_actions": player.n_actions}
    play = getattr(player, "play", None)
    if play is not None and not play.greedy:  # only then: a greedy player's manifest keeps its bytes
        who["play"] = play.record()
    return {
        "format_version": FORMAT_VERSION,
        "game": game,
        "player": who,
        "env": {
            "id": f"{game}NoFrameskip-v4",
            "preprocessing": "SB3 AtariWrapper defaults (noop<=30, skip 4 + max, FIRE reset, 84x84 gray INTER_AREA)",
            "frame_stack": 4,
            "ale_py": ale_py.__version__,
        },
        "protocol": protocol.identity(),
        "trajectories_count": len(records),
        "steps_count": int(sum(r["length"] for r in records)),
        "trajectories": records,
    }


def summarize(records: list[dict]) -> dict:
    """Per start condition: trajectories, steps, mean length; overall mean return and repeat share."""
    by: dict[int, list[dict]] = {}
    for r in records:
        by.setdefault(r["random_actions"], []).append(r)
    steps = sum(r["length"] for r in records)
    return {
        "conditions": {
            str(m): {
                "trajectories": len(rs),
                "steps": int(sum(r["length"] for r in rs)),
                "mean_length": float(np.mean([r["length"] for r in rs])),
            }
            for m, rs in sorted(by.items())
        },
        "trajectories": len(records),
        "steps": int(steps),
        "mean_return_raw": float(np.mean([r["return_raw"] for r in records])) if records else 0.0,
        "repeated_share": float(sum(r["repeated"] for r in records) / max(steps, 1)),
        "truncated": int(sum(r["truncated"] for r in records)),
    }


def ensure_dataset(
    game: str,
    player: Player,
    protocol: Protocol,
    cache_root: str | Path,
    *,
    n_envs: int = 16,
    workers: int = 0,
    env_backend: str = "python",
    trajectories: int | None = None,
    verify: str = "full",
) -> tuple[DatasetReader, dict]:
    """Return a reader over exactly the first ``trajectories`` trajectories (default: the
    protocol's count), generating whatever is missing. Safe to kill and rerun at any moment.
    Trajectories the folder holds beyond those (from a larger earlier request) stay on disk and
    in the manifest, but the reader does not show them.

    Returns ``(reader, info)``; ``info`` has the summary, whether anything was generated, the
    steps generated, the wall time and the disk size. ``n_envs``, ``workers`` and ``env_backend``
    (see :func:`~bc_lightning.vector_env.make_vec_env`) change the wall time only, never a byte.
    """
    check_game(game)
    check_player_fits(player, game, n_actions(game))
    n = protocol.trajectories if trajectories is None else int(trajectories)
    root = Path(cache_root).expanduser() / dataset_name(game, player, protocol)
    t0 = time.time()
    with dataset_lock(root) as writable:
        reader, target = _reusable(root, game, player, n, verify)
        if reader is not None:
            return reader, _info(reader.records, root, 0, 0.0, False)
        if not writable:
            raise DatasetError(
                f"the dataset at {root} is missing or incomplete, and {root} cannot be written. Set "
                "data.cache_root=<a writable folder> (or generate it there first).")
        done, generated, played = _generate_missing(root, game, player, protocol, target, n_envs, workers,
                                                       env_backend)
        records = [done[i] for i in range(target)]
        # Committed trajectories beyond n (from a larger earlier request) stay listed.
        while len(records) in done:
            records.append(done[len(records)])
        atomic_write_json(root / "manifest.json", _manifest(game, player, protocol, records))
        reader = DatasetReader(root, game=game, player_identity=player.identity, verify="none", trajectories=n)
    return reader, _info(records[:n], root, generated, time.time() - t0, played)


def _reusable(root: Path, game: str, player: Player, n: int, verify: str) -> tuple[DatasetReader | None, int]:
    """A reader over the first ``n`` trajectories when the folder holds them all, else ``None``
    and how many trajectories the folder must hold once completed (at least ``n``)."""
    manifest_p = root / "manifest.json"
    if not manifest_p.is_file():
        return None, n
    try:
        reader = DatasetReader(root, game=game, player_identity=player.identity, verify="none")
    except DatasetError as e:
        raise DatasetError(f"{e} Use another data.cache_root, or delete {root} to regenerate it.") from e
    # Trajectories whose record was deleted (what a damaged file's error advises) are
    # regenerated, and the manifest is rewritten with all it listed.
    deleted = [r["index"] for r in reader.records if not traj_paths(root, r["index"])[2].is_file()]
    if len(reader) >= n and not deleted:
        reader = DatasetReader(root, game=game, player_identity=player.identity, verify=verify, trajectories=n)
        log.info("reusing dataset %s (%d of its %d trajectories)", root, n, len(reader.manifest["trajectories"]))
        return reader, n
    if deleted:
        log.warning("regenerating deleted trajectories %s of %s", deleted, root)
    return None, max(n, len(reader))


def _generate_missing(root: Path, game: str, player: Player, protocol: Protocol, target: int, n_envs: int,
                      workers: int, env_backend: str) -> tuple[dict[int, dict], int, bool]:
    """Play every trajectory below ``target`` that is not committed (or is damaged): returns the
    records of all committed trajectories, the steps generated and whether any was played."""
    done = committed_records(root)
    for rec in list(done.values()):
        if rec["index"] < target:
            try:
                check_trajectory_files(root, rec, full=True)
            except DatasetError as e:
                log.warning("%s; regenerating trajectory %d", e, rec["index"])
                (root / "trajectories" / f"{rec['index']:05d}.json").unlink()
                done.pop(rec["index"])
    todo = [s for s in protocol.specs(target) if s.index not in done]
    if done:
        log.info("resuming %s: %d of %d trajectories already committed", root, len(done), target)
    generated = 0
    if todo:
        env = make_vec_env(game, min(n_envs, len(todo)), protocol.rules, workers=workers, backend=env_backend)
        log.info("generating %d trajectories of %s with %s into %s", len(todo), game, player.name, root)
        with progress(len(todo), f"generating {game}", "trajectories") as bar:
            def commit(ep) -> None:
                done[ep.spec.index] = write_trajectory(root, ep)
                bar.advance(1, steps=len(ep))

            generated = rollout(env, player, todo, commit)
        env.close()
    return done, generated, bool(todo)


def _info(records: list[dict], root: Path, steps: int, wall: float, generated: bool) -> dict:
    disk = sum(p.stat().st_size for p in (root / "trajectories").glob("*") if p.is_file())
    return {
        "dataset_dir": str(root.absolute()),
        "summary": summarize(records),
        "generated": generated,
        "generated_steps": int(steps),
        "wall_time_s": round(wall, 2),
        "steps_per_s": round(steps / wall, 1) if wall > 0 else None,
        "disk_bytes": int(disk),
    }


def ensure_configured_dataset(cfg: DictConfig, player: Player) -> tuple[DatasetReader, dict]:
    """:func:`ensure_dataset` with a command's settings (``game``, ``data.protocol``,
    ``data.cache_root``, ``data.n_envs``, ``data.workers``, ``data.env_backend``, ``data.verify``, ``trajectories``):
    the configured player's dataset, as ``generate`` and ``export`` get it."""
    return ensure_dataset(
        cfg.game.name, player, Protocol.from_config(cfg.data.protocol), cfg.data.cache_root,
        n_envs=cfg.data.n_envs, workers=cfg.data.workers, env_backend=cfg.data.env_backend, trajectories=cfg.get("trajectories"), verify=cfg.data.verify,
    )


def training_seeds(cfg: DictConfig, player) -> set[int]:
    """Seeds of the configured training data: from its manifest when it exists, and the
    protocol's derivation well beyond its count (datasets grow for Fig. 3)."""
    protocol = Protocol.from_config(cfg.data.protocol)
    seeds = {s.seed for s in protocol.specs(max(protocol.trajectories, 2000))}
    manifest = Path(cfg.data.cache_root).expanduser() / dataset_name(cfg.game.name, player, protocol) / "manifest.json"
    if manifest.is_file():
        log.info("dataset (its episode seeds are kept out of the evaluation): %s", manifest.parent)
        seeds |= {r["seed"] for r in json.loads(manifest.read_text())["trajectories"]}
    return seeds
