"""Generation, storage and the DataModule, on real Breakout data with small counts."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bc_lightning.data.datamodule import (
    AtariDataModule,
    split_trajectories,
    training_order,
)
from bc_lightning.data.dataset_builder import ensure_dataset
from bc_lightning.data.protocol import Protocol
from bc_lightning.data.store import DatasetError, DatasetReader
from bc_lightning.env_rules import EnvRules
from bc_lightning.envs import AtariVecEnv
from bc_lightning.players import RandomPlayer

from .conftest import TINY_TRAJ


def _checksums(reader: DatasetReader) -> list[tuple[str, str]]:
    return [(r["frames_sha256"], r["labels_sha256"]) for r in reader.records]


def test_protocol_mix_and_seeds():
    p = Protocol()
    specs = p.specs()
    counts = {m: sum(s.random_actions == m for s in specs) for m in (0, 75, 100)}
    assert counts == {0: 200, 75: 50, 100: 50}
    assert len({s.seed for s in specs}) == 300
    assert p.spec(123) == specs[123], "any trajectory can be regenerated alone"
    assert Protocol(trajectories=900).digest() == p.digest(), "extending keeps the same dataset"
    assert Protocol(rules=EnvRules(sticky_p=0.0)).digest() != p.digest()


def test_generation_is_deterministic(tiny_dataset, breakout_player, tiny_protocol, tmp_path):
    reader, info, _ = tiny_dataset
    # Another slot count, and the emulators in 2 worker processes: the bytes must not change.
    again, _ = ensure_dataset("Breakout", breakout_player, tiny_protocol, tmp_path, n_envs=4, workers=2)
    assert _checksums(again) == _checksums(reader)
    a = Path(reader.root, "manifest.json").read_bytes()
    b = Path(again.root, "manifest.json").read_bytes()
    assert a == b, "same config, seed and player give the same bytes"
    s = info["summary"]
    assert s["trajectories"] == TINY_TRAJ
    assert s["conditions"]["0"]["trajectories"] == 12
    assert 0.15 < s["repeated_share"] < 0.35


def test_stacks_are_the_observations_the_player_saw(tiny_dataset, breakout_player, tiny_protocol):
    """Replaying each trajectory from its seed alone reproduces every stored stack and label."""
    reader, _, _ = tiny_dataset
    env = AtariVecEnv("Breakout", 1, tiny_protocol.rules)
    checked_prefix = 0
    for rec in reader.records[:8]:
        tr = reader.trajectory(rec["index"])
        env.begin(0, rec["seed"], rec["random_actions"])
        if rec["random_actions"] == 0:
            assert not reader.stack(rec["index"], 0)[:3].any(), "zeros after a reset"
        else:
            checked_prefix += int(reader.stack(rec["index"], 0)[:3].any())
        for t in range(rec["length"]):
            assert np.array_equal(reader.stack(rec["index"], t), env.obs[0]), (rec["index"], t)
            assert breakout_player.act(env.obs[:1])[0] == tr.labels["selected"][t]
            res = env.step(tr.labels["selected"][t : t + 1].astype(np.int64))
            assert res.taken[0] == tr.labels["taken"][t]
            assert res.repeated[0] == tr.labels["repeated"][t]
        assert not env.active[0]
    assert checked_prefix > 0, "random-phase frames are in the first stacks"


@pytest.mark.slow
def test_kill_and_resume_gives_the_same_bytes(tiny_dataset, tmp_path):
    reader, _, _ = tiny_dataset
    cache = tmp_path / "killed"
    cmd = [
        sys.executable, "-m", "bc_lightning.generate", "game=Breakout", f"paths.cache_dir={cache}",
        f"data.protocol.trajectories={TINY_TRAJ}", "data.protocol.conditions=[[0,4],[30,1],[45,1]]",
        "data.protocol.max_steps=400", "data.n_envs=3", f"hydra.run.dir={tmp_path / 'run'}",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    tdir = cache / "datasets" / Path(reader.root).name / "trajectories"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(tdir.glob("*.json"))) < 4:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    committed = len(list(tdir.glob("*.json")))
    assert 0 < committed < TINY_TRAJ, "the kill landed mid-generation"
    assert not (tdir.parent / "manifest.json").exists(), "an unfinished dataset has no manifest"
    with pytest.raises(DatasetError, match="manifest.json does not exist"):
        DatasetReader(tdir.parent)
    subprocess.run(cmd, check=True, capture_output=True)
    resumed = DatasetReader(tdir.parent)
    assert _checksums(resumed) == _checksums(reader)
    assert (tdir.parent / "manifest.json").read_bytes() == (Path(reader.root) / "manifest.json").read_bytes()


def test_corrupt_truncated_and_wrong_dataset_refused(tiny_dataset, tmp_path):
    import shutil

    reader, _, _ = tiny_dataset
    copy = tmp_path / "copy"
    shutil.copytree(reader.root, copy)
    DatasetReader(copy, game="Breakout", player_identity=reader.manifest["player"]["identity"])
    with pytest.raises(DatasetError, match="holds Breakout data, but Pong was asked for"):
        DatasetReader(copy, game="Pong")
    with pytest.raises(DatasetError, match="not by the configured player"):
        DatasetReader(copy, player_identity="someoneelse")
    frames = copy / "trajectories" / "00003.frames.npy"
    data = bytearray(frames.read_bytes())
    data[-500] ^= 0xFF
    frames.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="00003.frames.npy is corrupt"):
        DatasetReader(copy)
    frames.write_bytes(bytes(data[:-7056]))
    with pytest.raises(DatasetError, match="00003.frames.npy is truncated"):
        DatasetReader(copy, verify="size")
    shutil.copy(Path(reader.root) / "trajectories" / "00003.frames.npy", frames)
    (copy / "trajectories" / "00005.labels.npy").unlink()
    with pytest.raises(DatasetError, match="00005.labels.npy is missing"):
        DatasetReader(copy, verify="size")
    (copy / "manifest.json").write_text("{not json")
    with pytest.raises(DatasetError, match="manifest.json is corrupt"):
        DatasetReader(copy)


def test_other_player_gets_its_own_dataset(tiny_dataset, tiny_protocol):
    reader, _, root = tiny_dataset
    other, _ = ensure_dataset("Breakout", RandomPlayer(4, 0), Protocol(trajectories=6, rules=EnvRules(max_steps=50)), root, n_envs=3)
    assert other.root != reader.root


def _paper_records(n: int) -> list[dict]:
    return [{"index": s.index, "random_actions": s.random_actions} for s in Protocol(trajectories=n).specs()]


def _mix(recs, idx) -> list[int]:
    return [sum(recs[i]["random_actions"] == m for i in idx) for m in (0, 75, 100)]


def test_split_counts_paper_protocol():
    recs = _paper_records(300)
    train, val = split_trajectories(recs, base=300)
    assert _mix(recs, train) == [160, 40, 40] and _mix(recs, val) == [40, 10, 10]
    assert not set(train) & set(val)
    more = _paper_records(900)
    train9, val9 = split_trajectories(more, base=300)
    assert val9 == val and train9 == train, "the split ignores what the cache holds beyond the base"


def test_training_sets_are_nested_and_independent_of_the_cache():
    """Fig. 3: the set of n is the first n of one order, the same for a cache of 300, 400 or 900."""
    orders = {}
    for held in (300, 400, 900):
        recs = _paper_records(held)
        pool, _ = split_trajectories(recs, base=300)
        orders[held] = training_order(recs, pool, base=300)
        # The default config (no data.train_trajectories) trains on the base pool: exactly 240.
        assert sorted(orders[held][: len(pool)]) == pool and len(pool) == 240
    assert orders[300] == orders[400][:240] == orders[900][:240]
    assert orders[900][:400] == orders[400][:340] + list(range(400, 460)), "extra trajectories in index order"
    recs = _paper_records(900)
    for n, mix in ((30, [20, 5, 5]), (60, [40, 10, 10]), (120, [80, 20, 20]), (240, [160, 40, 40])):
        assert _mix(recs, orders[900][:n]) == mix, n
    for n in range(1, 241):  # every prefix keeps the 4:1:1 mix as closely as whole numbers allow
        assert all(abs(got - n * w) < 1 for got, w in zip(_mix(recs, orders[900][:n]), (4 / 6, 1 / 6, 1 / 6))), n


def test_a_bigger_cache_trains_exactly_the_configured_trajectories(tiny_dataset, breakout_player, tmp_path):
    """A cache folder extended by a larger request (Fig. 3) must not leak into a default run."""
    import shutil

    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.data.datamodule_factory import build_datamodule

    _, _, root = tiny_dataset
    shutil.copytree(root, tmp_path / "datasets", symlinks=False, ignore=shutil.ignore_patterns(".lock"))
    protocol = Protocol(trajectories=TINY_TRAJ, conditions=((0, 4), (30, 1), (45, 1)), rules=EnvRules(max_steps=400))
    big, _ = ensure_dataset("Breakout", breakout_player, protocol, tmp_path / "datasets", n_envs=6,
                            trajectories=TINY_TRAJ + 6)
    assert len(big) == TINY_TRAJ + 6 and len(big.manifest["trajectories"]) == TINY_TRAJ + 6

    def dm(*extra: str):
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            cfg = compose("train", overrides=[
                f"paths.cache_dir={tmp_path}", f"data.protocol.trajectories={TINY_TRAJ}",
                "data.protocol.conditions=[[0,4],[30,1],[45,1]]", "data.protocol.max_steps=400",
                "data.n_envs=6", "data.workers=0", *extra])
        return build_datamodule(cfg, breakout_player)[0]

    default = dm()
    assert default.counts()["train_trajectories"] == 14 and default.counts()["val_trajectories"] == 4
    assert max(default.train_idx + default.val_idx) < TINY_TRAJ
    assert len(default.reader) == TINY_TRAJ, "the reader shows the configured trajectories only"
    bigger = dm("data.train_trajectories=17")
    assert bigger.train_idx == sorted(default.train_idx + [18, 19, 20]) and bigger.val_idx == default.val_idx
    smaller = dm("data.train_trajectories=7")
    assert set(smaller.train_idx) < set(default.train_idx)


def test_too_few_trajectories_for_split():
    recs = [{"index": i, "random_actions": 0} for i in range(3)]
    with pytest.raises(DatasetError, match="has 3 trajectories, but the split needs 300"):
        split_trajectories(recs, base=300)


def test_datamodule_batches_and_ddp_shards(tiny_dataset):
    from types import SimpleNamespace

    reader, _, _ = tiny_dataset
    dm = AtariDataModule(reader, base_trajectories=TINY_TRAJ, batch_size=32)
    c = dm.counts()
    assert c["val_trajectories"] == 4 and c["train_trajectories"] == 14
    obs, act = next(iter(dm.train_dataloader()))
    assert obs.shape == (32, 4, 84, 84) and str(obs.dtype) == "torch.uint8" and str(act.dtype) == "torch.int64"
    seen = []
    for rank in (0, 1):
        dm.trainer = SimpleNamespace(world_size=2, global_rank=rank)
        loader = dm.train_dataloader()
        seen.append([i for b in loader.sampler for i in b])
    dm.trainer = None
    a, b = set(seen[0]), set(seen[1])
    assert not a & b, "ranks train on disjoint samples"
    assert len(a) == len(b) and len(a | b) >= len(dm.train_set) - 1
    # A rank's batch is read from disk on demand: the dataset object holds no frames.
    assert sum(np.asarray(v).nbytes for v in vars(dm.train_set).values() if isinstance(v, np.ndarray)) < 1e6


def _copy_dataset(reader: DatasetReader, cache_root: Path) -> Path:
    """A copy of the session's dataset under ``cache_root``, where ensure_dataset will look for it."""
    import shutil

    copy = cache_root / Path(reader.root).name
    shutil.copytree(reader.root, copy)
    (copy / ".lock").unlink(missing_ok=True)
    return copy


def _all_bytes(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != ".lock"}


@pytest.mark.parametrize("damage", ["corrupt_frames", "truncated_frames", "missing_labels", "corrupt_npy_header",
                                    "manifest_gap"])
def test_repair_advice_followed_literally_gives_the_same_bytes(tiny_dataset, breakout_player, tiny_protocol,
                                                               tmp_path, damage):
    import re

    reader, _, _ = tiny_dataset
    copy = _copy_dataset(reader, tmp_path)
    want = _all_bytes(copy)
    frames = copy / "trajectories" / "00004.frames.npy"
    if damage == "corrupt_frames":
        data = bytearray(frames.read_bytes())
        data[-300] ^= 0xFF
        frames.write_bytes(bytes(data))
    elif damage == "truncated_frames":
        frames.write_bytes(frames.read_bytes()[:-100])
    elif damage == "corrupt_npy_header":
        frames.write_bytes(b"garbage!" + frames.read_bytes()[8:])
    elif damage == "manifest_gap":  # a middle entry lost from the manifest's list
        import json

        m = json.loads((copy / "manifest.json").read_text())
        del m["trajectories"][2]
        (copy / "manifest.json").write_text(json.dumps(m))
    else:
        (copy / "trajectories" / "00004.labels.npy").unlink()
    with pytest.raises(DatasetError) as e:
        ensure_dataset("Breakout", breakout_player, tiny_protocol, tmp_path, n_envs=6)
    advice = re.search(r"Delete (\S+), then rerun the same command", str(e.value))
    assert advice, str(e.value)
    Path(advice.group(1)).unlink()  # exactly what the message says, nothing more
    _, info = ensure_dataset("Breakout", breakout_player, tiny_protocol, tmp_path, n_envs=6)
    # A lost manifest entry needs no play: the manifest is rebuilt from the trajectories' records.
    assert info["generated"] == (damage != "manifest_gap")
    assert _all_bytes(copy) == want, "the regenerated dataset is byte-identical, manifest included"


def _read_only(monkeypatch, root: Path) -> None:
    """Make ``root`` read-only storage: permissions, and (as root, who ignores them) refused writes."""
    import builtins
    import errno
    import os

    for p in [root, *root.rglob("*")]:
        p.chmod(0o555 if p.is_dir() else 0o444)
    if os.geteuid() != 0:
        return
    prefix = str(root)
    real_open, real_os_open = builtins.open, os.open
    writes = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC

    def refuse(path):
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    def fake_open(file, mode="r", *a, **kw):
        if str(file).startswith(prefix) and any(c in mode for c in "wax+"):
            refuse(file)
        return real_open(file, mode, *a, **kw)

    def fake_os_open(path, flags, *a, **kw):
        if str(path).startswith(prefix) and flags & writes:
            refuse(path)
        return real_os_open(path, flags, *a, **kw)

    monkeypatch.setattr(builtins, "open", fake_open)
    monkeypatch.setattr(os, "open", fake_os_open)


def test_complete_dataset_on_read_only_storage_is_read(tiny_dataset, breakout_player, tiny_protocol, tmp_path,
                                                       monkeypatch):
    reader, _, _ = tiny_dataset
    copy = _copy_dataset(reader, tmp_path / "ro")
    incomplete = _copy_dataset(reader, tmp_path / "ro_incomplete")
    (incomplete / "manifest.json").unlink()
    try:
        _read_only(monkeypatch, tmp_path / "ro")
        _read_only(monkeypatch, tmp_path / "ro_incomplete")
        ro, info = ensure_dataset("Breakout", breakout_player, tiny_protocol, tmp_path / "ro", n_envs=6)
        assert _checksums(ro) == _checksums(reader) and not info["generated"]
        assert not (copy / ".lock").exists()
        with pytest.raises(DatasetError, match="cannot be written. Set data.cache_root"):
            ensure_dataset("Breakout", breakout_player, tiny_protocol, tmp_path / "ro_incomplete", n_envs=6)
    finally:
        monkeypatch.undo()
        for p in [tmp_path, *tmp_path.rglob("*")]:
            p.chmod(0o755 if p.is_dir() else 0o644)


def test_lock_never_follows_a_symlink(tiny_dataset, breakout_player, tiny_protocol, tmp_path):
    reader, _, _ = tiny_dataset
    copy = _copy_dataset(reader, tmp_path)
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    (copy / ".lock").symlink_to(victim)
    with pytest.raises(DatasetError, match=r"\.lock is a symbolic link"):
        ensure_dataset("Breakout", breakout_player, tiny_protocol, tmp_path, n_envs=6)
    assert victim.read_text() == "keep me\n"
