"""The C++ lockstep env (ale-py's AtariVectorEnv) against the factory's own, byte for byte."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bc_lightning.data.dataset_builder import ensure_dataset
from bc_lightning.data.protocol import Protocol
from bc_lightning.env_rules import EnvRules
from bc_lightning.envs import AtariVecEnv
from bc_lightning.envs_ale_vector import ALE_VECTOR_GAMES, ThreadedAtariVecEnv, first_noops, stream_seed
from bc_lightning.games import GAMES
from bc_lightning.players.player_interface import PolicyStep
from bc_lightning.rollout import EpisodeSpec, rollout
from bc_lightning.vector_env import make_vec_env, resolve_backend


class KeyedRandomPlayer:
    """Uniform actions drawn from (episode seed, step) alone, so both envs see the same player."""

    name = "keyed-random"

    def __init__(self, n_actions: int) -> None:
        self.n_actions = n_actions

    def act_policy(self, obs: np.ndarray, keys: np.ndarray) -> PolicyStep:
        a = [np.random.default_rng([max(int(s), 0), max(int(t), 0)]).integers(self.n_actions) for s, t in keys]
        return PolicyStep(np.asarray(a, np.int64), None, None)


def play(env, specs) -> dict:
    """Every episode's recorded arrays, by index."""
    out = {}

    def on_end(ep) -> None:
        out[ep.spec.index] = (ep.prefix, np.stack(ep.frames) if ep.frames else np.zeros(0), ep.arrays(), ep.truncated)

    rollout(env, KeyedRandomPlayer(env.n_actions), specs, on_end)
    env.close()
    return out


def assert_same_episodes(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for i in a:
        pa, fa, xa, ta = a[i]
        pb, fb, xb, tb = b[i]
        assert np.array_equal(pa, pb), f"episode {i}: the prefix differs"
        assert np.array_equal(fa, fb), f"episode {i}: the frames differ"
        for k in xa:
            assert np.array_equal(xa[k], xb[k]), f"episode {i}: {k} differs"
        assert ta == tb, f"episode {i}: truncated differs"


def specs_for(n: int, base: int, randoms=(0, 3, 30)) -> list[EpisodeSpec]:
    return [EpisodeSpec(i, base + 7919 * i, randoms[i % len(randoms)]) for i in range(n)]


@pytest.mark.parametrize("game", [pytest.param(g, marks=() if g == "Breakout" else pytest.mark.slow)
                                  for g in sorted(ALE_VECTOR_GAMES)])
def test_every_exact_game_plays_the_factorys_trajectories(game):
    """More episodes than slots (so slots are reused and the env reorders the queue), random starts
    that cross life losses, sticky actions, and two threads: every array equals the factory's."""
    rules = EnvRules(max_steps=150)
    specs = specs_for(14, 1000 + len(game))
    ours = play(ThreadedAtariVecEnv(game, 4, rules, threads=2), specs)
    assert_same_episodes(play(AtariVecEnv(game, 3, rules), specs), ours)


@pytest.mark.slow
@pytest.mark.parametrize("game", ["Breakout", "Qbert", "BeamRider"])
def test_natural_endings_and_whole_games_match(game):
    """Episodes to their natural end at the first life loss, and whole games (no life-loss rule,
    no sticky actions), where a game over also comes back through a reset."""
    for rules in (EnvRules(), EnvRules(sticky_p=0.0, terminal_on_life_loss=False, max_steps=700)):
        specs = specs_for(8, 77, randoms=(0, 40))
        assert_same_episodes(play(AtariVecEnv(game, 2, rules), specs), play(ThreadedAtariVecEnv(game, 3, rules), specs))


def test_truncation_inside_a_frame_skip_is_replayed_exactly(monkeypatch):
    """The ALE cuts an episode at a frame cap, even inside a frame skip, which the C++ env cannot
    do: such a trajectory is replayed in the in-process env. A cap of 401 frames makes every
    episode meet it (the real one is 108,000)."""
    import gymnasium as gym

    import bc_lightning.envs_ale_vector as vec

    real_make = gym.make
    monkeypatch.setattr(gym, "make", lambda env_id, **kw: real_make(env_id, max_num_frames_per_episode=401, **kw))
    monkeypatch.setattr(vec, "MAX_EPISODE_FRAMES", 401)
    rules = EnvRules(terminal_on_life_loss=False)
    specs = specs_for(8, 5, randoms=(0, 2))
    ref = play(AtariVecEnv("MsPacman", 2, rules), specs)
    assert all(t for *_, t in ref.values()), "every episode should end at the frame cap"
    assert_same_episodes(ref, play(ThreadedAtariVecEnv("MsPacman", 3, rules), specs))


def test_the_noop_streams_are_predicted_and_a_wrong_prediction_is_refused(monkeypatch):
    """The replayed mt19937 stream gives each seeded reset's no-op count, and a build that draws
    otherwise fails loudly instead of giving other trajectories."""
    import bc_lightning.envs_ale_vector as vec

    assert [vec._NoopStream(stream_seed(k)).pop() for k in range(1, 31)] == list(range(1, 31))
    assert 1 <= first_noops(12345) <= 30
    monkeypatch.setattr(vec._NoopStream, "_draw", lambda self: 31)
    env = ThreadedAtariVecEnv("Breakout", 2)
    with pytest.raises(RuntimeError, match="env_backend=python"):
        env.begin(0, 3)
        env.wait()
    env.close()


def test_backend_choice_and_refusals(monkeypatch):
    import bc_lightning.vector_env as vector_env

    assert ALE_VECTOR_GAMES == set(GAMES)
    assert {resolve_backend(g, "ale_vector") for g in GAMES} == {"ale_vector"}
    assert resolve_backend("Breakout") == "python"
    # A game left off the exact list is refused on ale_vector.
    monkeypatch.setattr(vector_env, "ALE_VECTOR_GAMES", ALE_VECTOR_GAMES - {"Pong"})
    with pytest.raises(ValueError, match="not exact for Pong"):
        make_vec_env("Pong", 2, backend="ale_vector")
    monkeypatch.undo()
    with pytest.raises(ValueError, match="env_backend='gpu'"):
        resolve_backend("Breakout", "gpu")
    env = make_vec_env("Breakout", 2, backend="ale_vector")
    env.begin(0, 3)
    env.begin(1, 4)
    env.wait()
    assert not env.active.any(), "Breakout's start (FIRE, then RIGHT) is played in the steps that follow"
    for _ in range(2):
        env.step(np.zeros(2, np.int64))
    assert env.active.all()
    with pytest.raises(ValueError, match="outside Breakout's 4 actions"):
        env.step(np.array([0, 4]))
    env.close()


def test_a_paper_protocol_dataset_has_the_same_manifest_on_both_backends(breakout_player, tiny_protocol, tmp_path):
    """The manifest's sha256 (it lists every file's checksum) is the same; so is every file."""
    a, _ = ensure_dataset("Breakout", breakout_player, tiny_protocol, tmp_path / "py", n_envs=6, env_backend="python")
    b, _ = ensure_dataset("Breakout", breakout_player, tiny_protocol, tmp_path / "cpp", n_envs=5, workers=2,
                          env_backend="ale_vector")
    ma, mb = Path(a.root, "manifest.json").read_bytes(), Path(b.root, "manifest.json").read_bytes()
    assert ma == mb
    for rec in json.loads(ma)["trajectories"]:
        name = f"{rec['index']:05d}"
        for fa in Path(a.root, "trajectories").glob(f"{name}*"):
            assert fa.read_bytes() == (Path(b.root, "trajectories") / fa.name).read_bytes()


class PixelSumImitator:
    """A fixed imitator that depends on the observation alone: the pixel sum modulo 4."""

    n_actions = 4

    def predict_actions(self, obs):
        return obs.long().sum(dim=(1, 2, 3)) % 4


@pytest.mark.slow
def test_algorithm1_gives_the_same_per_episode_results_on_both_backends(breakout_player):
    """A fixed imitator's per-episode results on both conditions, with random starts."""
    from bc_lightning.evaluation.algorithm1 import Condition, evaluate

    rules = EnvRules(max_steps=120)
    for cond in (Condition("interpolatory", 5, ((0, 1),), 900, rules), Condition("extrapolatory", 4, ((40, 1),), 901, rules)):
        res = {b: evaluate(breakout_player, {"clone": PixelSumImitator()}, "Breakout", cond, n_envs=3, env_backend=b)["clone"]
               for b in ("python", "ale_vector")}
        for k in ("mean", "se2", "confusion", "steps", "per_episode"):
            assert res["python"][k] == res["ale_vector"][k], k
