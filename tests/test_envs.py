"""The environment factory gives SB3's observations bit for bit, with our sticky and random starts."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_atari_env
from stable_baselines3.common.vec_env import VecFrameStack

from bc_lightning.env_rules import EnvRules
from bc_lightning.envs import AtariVecEnv, make_env
from bc_lightning.vector_env import make_vec_env
from bc_lightning.games import GAMES, UnknownGameError, check_game


@pytest.mark.parametrize("game", ["Breakout", "Pong", "MsPacman"])
def test_parity_with_sb3(game):
    """Our stacks equal make_atari_env + VecFrameStack(4) fed the same taken actions, step for step."""
    ours = AtariVecEnv(game, 1, EnvRules(sticky_p=0.25))
    rng = np.random.default_rng(7)
    compared = repeats = 0
    for seed, n_random in [(3, 40), (11, 0), (5, 120), (8, 0), (21, 60), (2, 0), (13, 10)]:
        ours.begin(0, seed, n_random=n_random)
        sb3 = VecFrameStack(make_atari_env(f"{game}NoFrameskip-v4", n_envs=1, seed=seed), 4)
        obs = sb3.reset()
        for a in ours.random_actions[0]:
            obs, _, _, _ = sb3.step(np.array([a]))
        assert np.array_equal(obs[0].transpose(2, 0, 1), ours.obs[0]), "after the random phase"
        for _ in range(120):
            res = ours.step(rng.integers(0, ours.n_actions, size=1))
            obs, reward, done, info = sb3.step(res.taken[:1])
            repeats += int(res.repeated[0])
            assert reward[0] == np.sign(res.reward[0])
            assert done[0] == res.done[0]
            if res.done[0]:
                break
            assert np.array_equal(obs[0].transpose(2, 0, 1), ours.obs[0])
            compared += 1
        sb3.close()
    assert compared >= 200
    assert repeats > 0


def test_sticky_actions_and_selected_vs_taken():
    env = AtariVecEnv("Pong", 2, EnvRules(sticky_p=0.25))
    env.begin(0, 1)
    env.begin(1, 2)
    sel = np.array([2, 3])
    taken, rep = [], []
    prev = None
    for k in range(400):
        res = env.step(sel if k % 2 else sel[::-1].copy())
        taken.append(res.taken[0])
        rep.append(res.repeated[0])
        s = (sel if k % 2 else sel[::-1])[0]
        if res.repeated[0]:
            assert res.taken[0] == prev
        else:
            assert res.taken[0] == s
        prev = res.taken[0]
    assert not rep[0], "the first step has no previous action to repeat"
    assert 0.18 < np.mean(rep) < 0.32


def test_terminal_on_life_loss_switch():
    """On: the trajectory ends at the first life loss. Off: it goes on with fewer lives."""
    on = AtariVecEnv("Breakout", 1, EnvRules(sticky_p=0.0))
    on.begin(0, 4)
    rng = np.random.default_rng(0)
    lives = []
    while on.active[0]:
        lives.append(on.step(rng.integers(0, 4, size=1)).lives[0])
    assert lives[-1] == lives[0] - 1 and len(set(lives[:-1])) == 1

    off = AtariVecEnv("Breakout", 1, EnvRules(sticky_p=0.0, terminal_on_life_loss=False, max_steps=600))
    off.begin(0, 4)
    seen = set()
    while off.active[0]:
        seen.add(int(off.step(rng.integers(0, 4, size=1)).lives[0]))
    assert len(seen) > 1


def test_same_seed_same_trajectory():
    def play(seed):
        env = AtariVecEnv("Breakout", 1)
        env.begin(0, seed, n_random=20)
        frames = [env.obs[0].copy()]
        while env.active[0]:
            env.step(np.array([1]))
            frames.append(env.obs[0].copy())
        return np.stack(frames)

    assert np.array_equal(play(9), play(9))
    assert not np.array_equal(play(9), play(10))


def test_unknown_game_lists_the_eight():
    with pytest.raises(UnknownGameError) as e:
        check_game("Tetris")
    for g in GAMES:
        assert g in str(e.value)
    with pytest.raises(UnknownGameError):
        make_env("breakout")


@pytest.mark.parametrize("workers", [0, 1])
def test_out_of_range_action_refused(workers):
    env = make_vec_env("Breakout", 1, workers=workers)
    env.begin(0, 0)
    with pytest.raises(ValueError, match="outside Breakout's 4 actions"):
        env.step(np.array([4]))
    env.close()


@pytest.mark.parametrize("game", sorted(__import__("bc_lightning.envs", fromlist=["x"]).FAST_RESEED_GAMES))
def test_fast_reseed_is_bit_identical_to_a_full_seeded_reset(game):
    """The fast path of AtariVecEnv.begin must equal reset(seed=...) exactly, for every game it serves."""
    full = make_env(game, terminal_on_life_loss=False)
    # The first seed plays on a freshly built env (the ROM loaded by gym.make only), the others
    # after a trajectory from another seed.
    fast = AtariVecEnv(game, 1, EnvRules(sticky_p=0.0, terminal_on_life_loss=False, max_steps=250))
    for seed in (7, 99, 5):
        fast.begin(0, seed)
        frame, _ = full.reset(seed=seed)
        assert np.array_equal(fast.obs[0, -1], frame[..., 0])
        rng = np.random.default_rng(seed)
        while fast.active[0]:
            a = int(rng.integers(fast.n_actions))
            res = fast.step(np.array([a]))
            frame, reward, terminated, truncated, _ = full.step(a)
            assert res.reward[0] == reward
            if res.done[0]:
                break
            assert np.array_equal(fast.obs[0, -1], frame[..., 0])


def _trajectory(env: AtariVecEnv, seed: int, n_random: int) -> tuple[list[int], list[int], np.ndarray]:
    """Slot 0 plays one trajectory to its natural end with seeded random selections:
    (random actions, taken actions, stacks (L, 4, 84, 84) the player acted on)."""
    env.begin(0, seed, n_random=n_random)
    rng = np.random.default_rng(seed + 1)
    stacks, taken = [env.obs[0].copy()], []
    while env.active[0]:
        res = env.step(rng.integers(0, env.n_actions, size=1))
        taken.append(int(res.taken[0]))
        if not res.done[0]:
            stacks.append(env.obs[0].copy())
    assert not res.truncated[0], "played to its natural end"
    return list(env.random_actions[0]), taken, np.stack(stacks)


def _sb3_stacks(game: str, seed: int, random_actions: list[int], taken: list[int]) -> np.ndarray:
    """SB3's make_atari_env + VecFrameStack(4), fresh, fed the same actions: its stacks until done."""
    sb3 = VecFrameStack(make_atari_env(f"{game}NoFrameskip-v4", n_envs=1, seed=seed), 4)
    obs = sb3.reset()
    for a in random_actions:
        obs, _, _, _ = sb3.step(np.array([a]))
    out = [obs[0].transpose(2, 0, 1).copy()]
    for a in taken:
        obs, _, done, _ = sb3.step(np.array([a]))
        if done[0]:
            break
        out.append(obs[0].transpose(2, 0, 1).copy())
    sb3.close()
    return np.stack(out)


_GAMES_SLOW_BUT_SEAQUEST = [g if g == "Seaquest" else pytest.param(g, marks=pytest.mark.slow) for g in sorted(GAMES)]


@pytest.mark.parametrize("game", _GAMES_SLOW_BUT_SEAQUEST)
def test_a_reused_slot_plays_what_fresh_slots_and_sb3_play(game):
    """One slot plays trajectories back to back, each to its natural end with life-loss terminals
    (the protocol): every one equals a fresh slot's and SB3's, so any trajectory can be
    regenerated alone. Seaquest (12 in a row) runs by default; every game with ``-m slow``."""
    from bc_lightning.data.protocol import derive_seed

    reused = AtariVecEnv(game, 1, EnvRules(sticky_p=0.25))
    for k in range(12 if game == "Seaquest" else 10):
        seed, n_random = derive_seed(0, k), (0, 30)[k % 2]
        rand, taken, stacks = _trajectory(reused, seed, n_random)
        fresh = AtariVecEnv(game, 1, EnvRules(sticky_p=0.25))
        f_rand, f_taken, f_stacks = _trajectory(fresh, seed, n_random)
        fresh.close()
        assert (rand, taken) == (f_rand, f_taken) and np.array_equal(stacks, f_stacks), f"trajectory {k + 1}: reused slot != fresh slot"
        assert np.array_equal(stacks, _sb3_stacks(game, seed, rand, taken)), f"trajectory {k + 1}: != SB3"
    reused.close()


class _ObsHashPlayer:
    """Actions that depend on the observation alone, like a real policy's (any game, no weights)."""

    name = "obs-hash"

    def __init__(self, n_actions: int) -> None:
        self.n_actions = n_actions
        self.identity = f"obs-hash-{n_actions}"

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.array([zlib.crc32(o.tobytes()) % self.n_actions for o in obs], np.int64)


@pytest.mark.parametrize("game", _GAMES_SLOW_BUT_SEAQUEST)
def test_dataset_is_the_same_with_1_and_8_envs(game, tmp_path):
    """n_envs=1 plays all 8 trajectories in one reused slot; n_envs=8 gives each a fresh slot."""
    from bc_lightning.data.dataset_builder import ensure_dataset
    from bc_lightning.data.protocol import Protocol

    player = _ObsHashPlayer(GAMES[game])
    protocol = Protocol(trajectories=8, conditions=((0, 1), (30, 1)), rules=EnvRules(max_steps=1000))
    one, _ = ensure_dataset(game, player, protocol, tmp_path / "one", n_envs=1)
    eight, _ = ensure_dataset(game, player, protocol, tmp_path / "eight", n_envs=8)
    assert (Path(one.root) / "manifest.json").read_bytes() == (Path(eight.root) / "manifest.json").read_bytes()


def _play(env, specs, player=None):
    from bc_lightning.rollout import rollout

    class _Random:  # a seeded stand-in for a policy; the point here is the env, not the player
        def __init__(self):
            self.rng = np.random.default_rng(0)

        def act(self, obs):
            return self.rng.integers(0, env.n_actions, size=len(obs))

    eps = []
    rollout(env, player or _Random(), specs, eps.append)
    env.close()
    return {e.spec.index: e for e in eps}


@pytest.mark.slow
def test_worker_processes_give_the_same_episodes_bit_for_bit(breakout_player):
    """make_vec_env(workers=2) plays the same trajectories as the in-process env, byte for byte."""
    from bc_lightning.rollout import EpisodeSpec

    specs = [EpisodeSpec(i, 500 + i, (0, 30, 45)[i % 3]) for i in range(7)]
    ours = _play(make_vec_env("Breakout", 4, EnvRules(max_steps=150), workers=0), specs, breakout_player)
    par = make_vec_env("Breakout", 4, EnvRules(max_steps=150), workers=2)
    assert type(par).__name__ == "ParallelAtariVecEnv"
    theirs = _play(par, specs, breakout_player)
    assert sorted(ours) == sorted(theirs) == list(range(7))
    for i, a in ours.items():
        b = theirs[i]
        assert np.array_equal(a.prefix, b.prefix)
        assert np.array_equal(np.stack(a.frames), np.stack(b.frames)), i
        for k, v in a.arrays().items():
            assert np.array_equal(v, b.arrays()[k]), (i, k)


def test_a_dead_worker_is_reported_not_hung():
    env = make_vec_env("Breakout", 2, workers=2)
    env.begin(0, 1)
    env.begin(1, 2)
    env.wait()
    env._procs[1].kill()
    env._procs[1].wait()
    with pytest.raises(RuntimeError, match="worker 1 for Breakout died"):
        env.step(np.zeros(2, np.int64))
    env.close()


def test_a_kill_during_worker_start_up_leaves_nothing_behind():
    """SIGKILL while the workers start: no shared-memory file left, no orphan traceback in the log."""
    import glob
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    before = set(glob.glob("/dev/shm/bc_lightning_obs_*"))
    code = ("from bc_lightning.vector_env import make_vec_env\nprint('starting', flush=True)\n"
            "make_vec_env('Breakout', 2, workers=2)\nprint('started', flush=True)\n")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=env)
    assert p.stdout.readline().strip() == "starting"
    time.sleep(0.3)  # the workers are importing the emulator: start-up is under way
    p.send_signal(signal.SIGKILL)
    p.wait()
    killed = time.monotonic()
    # The orphaned workers still hold the pipes: this returns once they have exited.
    out, err = p.communicate(timeout=120)
    lingered = time.monotonic() - killed
    assert "started" not in out, "the kill came after start-up: the test proves nothing"
    # They die with their parent (the kernel's parent-death signal), not once their imports finish.
    assert lingered < 1.0, f"the orphaned workers lingered {lingered:.1f} s"
    assert set(glob.glob("/dev/shm/bc_lightning_obs_*")) - before == set()
    assert "Traceback" not in err and "BrokenPipeError" not in err, err


def test_one_set_of_env_rules_and_one_lockstep_interface():
    """The sticky p, life-loss rule and step cap live in one EnvRules: the data protocol, the
    evaluation conditions, both lockstep envs and the paper's protocol read the same object, and
    the step cap is written in one place. make_vec_env returns a LockstepEnv either way."""
    from pathlib import Path

    from bc_lightning.data.protocol import Protocol
    from bc_lightning.env_rules import PAPER_RULES
    from bc_lightning.envs import LockstepEnv
    from bc_lightning.evaluation.algorithm1 import Condition
    from bc_lightning.paper import PROTOCOL

    assert Protocol().rules == PAPER_RULES == EnvRules(0.25, True, 27_000)
    assert Condition(name="x", episodes=1, conditions=((0, 1),), seed=0).protocol().rules == PAPER_RULES
    assert {k: PROTOCOL[k] for k in ("sticky_p", "terminal_on_life_loss", "max_steps")} == PAPER_RULES.as_dict()
    rules = EnvRules(sticky_p=0.0, max_steps=50)
    for workers in (0, 1):
        env = make_vec_env("Breakout", 1, rules, workers=workers)
        try:
            assert isinstance(env, LockstepEnv) and env.rules == rules
        finally:
            env.close()
    package = Path(__file__).resolve().parents[1] / "bc_lightning"
    holders = [p.name for p in package.rglob("*.py") if "27_000" in p.read_text() or "27000" in p.read_text()]
    assert holders == ["env_rules.py"], holders
    with pytest.raises(ValueError, match="sticky_p"):
        EnvRules(sticky_p=1.0)


def test_module_names_say_their_role():
    """The entry points (train, generate, evaluate) no longer share a name with a library module."""
    from pathlib import Path

    package = Path(__file__).resolve().parents[1] / "bc_lightning"
    for entry in ("train.py", "generate.py"):
        assert [p.relative_to(package).as_posix() for p in package.rglob(entry)] == [entry]
    assert (package / "players" / "ppo_training.py").is_file() and (package / "data" / "dataset_builder.py").is_file()
    assert (package / "data" / "datamodule_factory.py").is_file()
    assert "def build_datamodule" not in (package / "train.py").read_text()


def test_the_action_label_table_is_what_the_emulator_says():
    """games.ACTION_LABELS is a table (no emulator per call); it must equal ALE's own meanings."""
    from bc_lightning.envs import make_env
    from bc_lightning.games import ACTION_LABELS, GAMES, action_labels

    assert set(ACTION_LABELS) == set(GAMES)
    for game in GAMES:
        env = make_env(game)
        try:
            assert action_labels(game) == list(env.unwrapped.get_action_meanings()), game
        finally:
            env.close()
        assert len(ACTION_LABELS[game]) == GAMES[game], game


def test_the_sticky_rule_is_one_function_that_draws_once_per_step_with_a_previous_action():
    """env_rules.sticky_action: repeat the previous taken action with probability p; one draw per
    step that has a previous action (none before the first), so the stream never depends on p."""
    import numpy as np

    from bc_lightning.env_rules import sticky_action

    assert sticky_action(3, -1, np.random.default_rng(0), 0.99) == (3, False)
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    for p in (0.0, 0.25):
        sticky_action(1, 2, a, p)
    b.random(), b.random()
    assert a.random() == b.random(), "one draw per call with a previous action, whatever p"
    rng = np.random.default_rng(1)
    repeats = sum(sticky_action(0, 5, rng, 0.25)[1] for _ in range(4000))
    assert abs(repeats / 4000 - 0.25) < 0.03
    import bc_lightning.envs as envs
    import bc_lightning.players.score as score

    assert not hasattr(envs, "check_sticky_p"), "p is checked where it is defined, in EnvRules"
    with pytest.raises(ValueError, match="sticky_p"):
        score.play_games(None, "Breakout", sticky_p=1.0)  # refused before any emulator starts


def test_the_rules_are_written_once_in_yaml_and_every_protocol_takes_them():
    """conf/rules/paper.yaml: rules.sticky_p=0 reaches the dataset's protocol and every condition;
    the defaults are the paper's (PAPER_RULES), and one key still overrides one protocol."""
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.data.protocol import Protocol
    from bc_lightning.env_rules import PAPER_RULES
    from bc_lightning.evaluation.algorithm1 import Condition

    def rules_of(*overrides):
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            cfg = compose("train", overrides=list(overrides))
        return Protocol.from_config(cfg.data.protocol).rules, [Condition.from_config(cfg.eval[c]).protocol().rules
                                                              for c in ("interpolatory", "extrapolatory")]

    data, conds = rules_of()
    assert data == PAPER_RULES and conds == [PAPER_RULES, PAPER_RULES]
    data, conds = rules_of("rules.sticky_p=0")
    assert data.sticky_p == 0 and [c.sticky_p for c in conds] == [0, 0]
    data, conds = rules_of("eval.extrapolatory.sticky_p=0.5")
    assert data.sticky_p == 0.25 and [c.sticky_p for c in conds] == [0.25, 0.5]
    literal = [p.relative_to(conf_dir()).as_posix() for p in conf_dir().rglob("*.yaml")
               if any(v in p.read_text() for v in ("sticky_p: 0.25", "max_steps: 27000", "terminal_on_life_loss: true"))]
    assert literal == ["rules/paper.yaml"], literal
