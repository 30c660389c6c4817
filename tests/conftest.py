"""Shared fixtures: real games, tiny budgets."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# Tests never touch the network. One torch thread: the tiny models gain nothing from a second,
# and on 2 cores shared with the emulator processes a second OpenMP thread spins while they run
# (the quick end-to-end test took 224 s with 2 threads beside another job, 40 s with 1).
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
PAPER_WEIGHTS = REPO.parent / "shared" / "paper" / "weights"

#: The tiny protocol used by data tests: 18 trajectories keep the 4:1:1 mix (12/3/3).
TINY_TRAJ = 18


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny CPU training runs are fastest on one thread (and far slower on a busy 2-core box)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def breakout_player():
    from bc_lightning.players import load_embedded

    return load_embedded("Breakout")


@pytest.fixture(scope="session")
def tiny_protocol():
    from bc_lightning.data.protocol import Protocol
    from bc_lightning.env_rules import EnvRules

    # Short random phases keep the test fast while still crossing life losses.
    return Protocol(trajectories=TINY_TRAJ, conditions=((0, 4), (30, 1), (45, 1)), rules=EnvRules(max_steps=400))


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory, breakout_player, tiny_protocol):
    """A real Breakout dataset generated once per session: (reader, info, cache_root)."""
    from bc_lightning.data.dataset_builder import ensure_dataset

    root = tmp_path_factory.mktemp("cache")
    reader, info = ensure_dataset("Breakout", breakout_player, tiny_protocol, root, n_envs=6)
    return reader, info, root
