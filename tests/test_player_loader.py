"""The pickle-free player loader: SB3's exact actions, old zoo files, SB2 zoo files, attacks refused."""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import subprocess
import sys
import types
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from bc_lightning.env_rules import EnvRules
from bc_lightning.envs import make_sb3_vec_env
from bc_lightning.players import PlayerLoadError, load_embedded, load_file, load_player, load_policy, player_record
from bc_lightning.players.sources import EMBEDDED_DIR

REPO = Path(__file__).resolve().parents[1]
# Test data, present in CI; BC_LIGHTNING_SHARED points elsewhere (a worktree outside the repo's parent).
SHARED_PLAYERS = Path(os.environ.get("BC_LIGHTNING_SHARED", REPO.parent / "shared")) / "players"
# Small forward passes are far faster on one thread on a busy 2-core machine.
pytestmark = pytest.mark.usefixtures("one_torch_thread")
needs_shared = pytest.mark.skipif(not SHARED_PLAYERS.is_dir(), reason=f"test data {SHARED_PLAYERS} is absent")


@pytest.fixture(scope="module")
def breakout_stacks() -> np.ndarray:
    """Real Breakout stacks, uint8 (600, 4, 84, 84): 6 envs, 100 random steps each (FIRE included)."""
    venv = make_sb3_vec_env("Breakout", 6, 7)
    rng = np.random.default_rng(0)
    obs, out = venv.reset(), []
    for _ in range(100):
        out.append(obs.transpose(0, 3, 1, 2).copy())
        obs, *_ = venv.step(rng.integers(0, 4, 6))
    venv.close()
    return np.concatenate(out)


def _observations(space_shape: tuple[int, ...], stacks: np.ndarray | None, n: int = 1200) -> np.ndarray:
    rng = np.random.default_rng(1)
    if stacks is None:  # CartPole: values around and beyond the training range
        return (rng.standard_normal((n, *space_shape)) * np.array([1.0, 2.0, 0.2, 2.0])).astype(np.float32)
    rand = rng.integers(0, 256, (n - len(stacks), *space_shape), dtype=np.uint8)
    return np.concatenate([stacks, rand])


def _spread_weights(policy: nn.Module, seed: int) -> None:
    """Random weights with enough spread that the greedy actions vary from observation to observation."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in policy.parameters():
            # He-scaled weights keep the signal's spread through the ReLU stack; small biases.
            scale = (2.0 / p[0].numel()) ** 0.5 if p.ndim > 1 else 0.01
            p.copy_(torch.randn(p.shape, generator=g) * scale)


CASES = [
    ("DQN", "CnnPolicy", {}), ("QRDQN", "CnnPolicy", {}), ("PPO", "CnnPolicy", {}), ("A2C", "CnnPolicy", {}),
    ("PPO", "CnnPolicy", {"share_features_extractor": False}),
    ("DQN", "MlpPolicy", {}), ("QRDQN", "MlpPolicy", {"n_quantiles": 7}), ("PPO", "MlpPolicy", {}),
    ("A2C", "MlpPolicy", {"share_features_extractor": False, "net_arch": [32, 16]}),
    ("PPO", "MlpPolicy", {"activation_fn": nn.ReLU, "net_arch": {"pi": [32], "vf": [8, 8]}}),
]


@pytest.mark.parametrize(("algo", "policy", "kwargs"), CASES, ids=[f"{a}-{p}-{i}" for i, (a, p, _) in enumerate(CASES)])
def test_same_greedy_actions_as_sb3(tmp_path, breakout_stacks, algo, policy, kwargs):
    """Zips saved by current SB3 / sb3-contrib: exactly SB3's predict(deterministic=True) on >= 1,000 observations."""
    import gymnasium as gym
    import sb3_contrib
    import stable_baselines3 as sb3

    cls = getattr(sb3, algo, None) or getattr(sb3_contrib, algo)
    cnn = policy == "CnnPolicy"
    env = make_sb3_vec_env("Breakout", 1, 0) if cnn else gym.make("CartPole-v1")
    extra = {"buffer_size": 100} if algo in ("DQN", "QRDQN") else {}
    model = cls(policy, env, device="cpu", policy_kwargs=kwargs or None, **extra)
    _spread_weights(model.policy, seed=len(algo) + len(kwargs))
    model.save(tmp_path / "agent.zip")
    obs = _observations(tuple(model.observation_space.shape), breakout_stacks if cnn else None)
    loaded = load_policy(tmp_path / "agent.zip")
    assert loaded.obs_shape == tuple(model.observation_space.shape) and loaded.algo == algo.lower()
    for batch in np.array_split(obs, 6):
        ref, _ = model.policy.predict(batch, deterministic=True)
        ours = loaded.act(batch)
        assert ours.dtype == np.int64
        np.testing.assert_array_equal(ours, ref)
    all_ours = loaded.act(obs)
    assert len(np.unique(all_ours)) > 1, "the weights must make the greedy action vary, else equality proves little"
    if hasattr(env, "close"):
        env.close()


@pytest.mark.parametrize("game", ["Breakout", "Pong"])
def test_embedded_players_act_exactly_as_through_sb3(game, breakout_stacks):
    """The shipped players give SB3's own actions (the old, pickle-loading path) on 1,000+ real stacks."""
    path = EMBEDDED_DIR / f"{game}.zip"
    new, old = load_embedded(game), load_player(path, game, trust_pickle=True)
    assert (new.identity, new.name) == (old.identity, f"embedded-ppo-{game}") and new.format == "sb3-zip"
    if game == "Breakout":
        stacks = breakout_stacks
    else:
        venv = make_sb3_vec_env(game, 6, 7)
        rng = np.random.default_rng(0)
        obs, out = venv.reset(), []
        for _ in range(100):
            out.append(obs.transpose(0, 3, 1, 2).copy())
            obs, *_ = venv.step(rng.integers(0, new.n_actions, 6))
        venv.close()
        stacks = np.concatenate(out)
    stacks = np.concatenate([stacks, np.random.default_rng(2).integers(0, 256, (400, 4, 84, 84), dtype=np.uint8)])
    for batch in np.array_split(stacks, 4):
        np.testing.assert_array_equal(new.act(batch), old.act(batch))
    assert len(np.unique(new.act(stacks[:600]))) > 1


@pytest.mark.parametrize(("game", "trajectories"), [("Breakout", 6), ("Pong", 3)])
def test_embedded_dataset_bytes_unchanged(tmp_path, game, trajectories):
    """A small dataset generated by the new loader is byte-identical (manifest included) to one
    generated by SB3's own loader, the path `generate` used before."""
    from bc_lightning.data.dataset_builder import ensure_dataset
    from bc_lightning.data.protocol import Protocol

    protocol = Protocol(trajectories=trajectories, conditions=((0, 4), (30, 1), (45, 1)), rules=EnvRules(max_steps=300))
    path = EMBEDDED_DIR / f"{game}.zip"
    roots = {}
    for label, player in (("old", load_player(path, game, trust_pickle=True, name=f"embedded-ppo-{game}")),
                          ("new", load_embedded(game))):
        reader, _ = ensure_dataset(game, player, protocol, tmp_path / label, n_envs=3)
        roots[label] = Path(reader.root)
    files = {lbl: sorted(p.relative_to(r) for p in r.rglob("*") if p.is_file()) for lbl, r in roots.items()}
    assert files["old"] == files["new"] and roots["old"].name == roots["new"].name
    assert Path("manifest.json") in files["new"]
    for rel in files["old"]:
        assert (roots["old"] / rel).read_bytes() == (roots["new"] / rel).read_bytes(), rel


def _play(act, env_id: str, episodes: int = 10) -> np.ndarray:
    import gymnasium as gym

    env = gym.make(env_id)
    scores = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=1000 + ep)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(int(act(obs[None])[0]))
            total += r
            done = term or trunc
        scores.append(total)
    env.close()
    return np.array(scores)


@needs_shared
@pytest.mark.parametrize(("name", "env_id", "floor"), [
    ("dqn-CartPole-v1.zip", "CartPole-v1", 475), ("ppo-CartPole-v1.zip", "CartPole-v1", 475),
    ("qrdqn-Acrobot-v1.zip", "Acrobot-v1", -100)])
def test_old_sb3_zoo_zips_play_at_zoo_level(monkeypatch, name, env_id, floor):
    """SB3 1.0rc0 / Python 3.7 / gym-space zips load with `gym` absent and score at the zoo's level."""
    monkeypatch.setitem(sys.modules, "gym", None)  # any `import gym` now fails
    policy = load_policy(SHARED_PLAYERS / "sb3-zoo-2021" / name)
    scores = _play(policy.act, env_id)
    assert scores.mean() >= floor, scores


@needs_shared
@pytest.mark.parametrize(("env_id", "floor"), [("CartPole-v1", 475), ("Acrobot-v1", -100)])
def test_sb2_zoo_pickles_play_at_zoo_level(env_id, floor):
    """The paper's player family (SB2 zoo v1.4 DQN .pkl): dueling MLP with layer norm, greedy."""
    policy = load_policy(SHARED_PLAYERS / "sb2-zoo-v1.4" / "dqn" / f"{env_id}.pkl")
    assert policy.format == "sb2-pkl" and "mlp[64]+layernorm" in policy.details
    scores = _play(policy.act, env_id)
    assert scores.mean() >= floor, scores


@needs_shared
def test_sb2_parameter_noise_layout_refused():
    with pytest.raises(PlayerLoadError, match="MountainCar-v0.pkl.*parameter noise"):
        load_policy(SHARED_PLAYERS / "sb2-zoo-v1.4" / "dqn" / "MountainCar-v0.pkl")


class _TorchDuelingNature(nn.Module):
    """A reference dueling Nature-CNN in torch conventions (NCHW, OIHW, NCHW flatten)."""

    def __init__(self, n_actions: int) -> None:
        super().__init__()
        self.c1, self.c2, self.c3 = nn.Conv2d(4, 32, 8, 4), nn.Conv2d(32, 64, 4, 2), nn.Conv2d(64, 64, 3, 1)
        self.fc, self.a, self.v = nn.Linear(3136, 512), nn.Linear(512, n_actions), nn.Linear(512, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.float() / 255.0
        x = torch.relu(self.c3(torch.relu(self.c2(torch.relu(self.c1(x))))))
        h = torch.relu(self.fc(x.flatten(1)))
        a = self.a(h)
        return self.v(h) + a - a.mean(1, keepdim=True)

    def tf_params(self) -> list[np.ndarray]:
        """The online network in SB2's TensorFlow order and conventions: HWIO kernels, (in, out)
        dense kernels, the first dense layer's rows in NHWC flatten order."""
        out = []
        for c in (self.c1, self.c2, self.c3):
            out += [c.weight.detach().permute(2, 3, 1, 0).numpy(), c.bias.detach().numpy()]
        fc = self.fc.weight.detach().reshape(512, 64, 7, 7).permute(0, 2, 3, 1).reshape(512, 3136)
        out += [fc.T.numpy(), self.fc.bias.detach().numpy()]
        for lin in (self.a, self.v):
            out += [lin.weight.detach().T.numpy(), lin.bias.detach().numpy()]
        return [np.ascontiguousarray(p, dtype=np.float32) for p in out]


def _fake_modules(names: dict[str, list[str]]) -> dict[str, types.ModuleType]:
    """Stand-in modules so pickle can name gym / stable_baselines classes that are not installed."""
    mods = {}
    for mod, classes in names.items():
        m = types.ModuleType(mod)
        for c in classes:
            setattr(m, c, type(c, (), {"__module__": mod}))
        mods[mod] = m
    return mods


def _sb2_pickle(data_extra: dict, params: list, obs_shape, n_actions: int, monkeypatch, payload=None) -> bytes:
    mods = _fake_modules({"gym": [], "gym.spaces": [], "gym.spaces.box": ["Box"], "gym.spaces.discrete": ["Discrete"],
                          "stable_baselines": [], "stable_baselines.deepq": [],
                          "stable_baselines.deepq.policies": ["CnnPolicy"]})
    with monkeypatch.context() as m:
        for name, mod in mods.items():
            m.setitem(sys.modules, name, mod)
        box = mods["gym.spaces.box"].Box()
        box.__dict__.update(shape=tuple(obs_shape), dtype=np.dtype("uint8"), low=np.zeros(obs_shape, np.uint8),
                            high=np.full(obs_shape, 255, np.uint8))
        disc = mods["gym.spaces.discrete"].Discrete()
        disc.__dict__.update(n=n_actions, shape=(), dtype=np.dtype("int64"))
        data = {**({"exploration_schedule": payload} if payload is not None else {}), "gamma": 0.99, "param_noise": False, "observation_space": box, "action_space": disc,
                "policy": mods["stable_baselines.deepq.policies"].CnnPolicy, **data_extra}
        return pickle.dumps((data, params), protocol=4)


def test_sb2_atari_layout_gives_the_reference_q_values(tmp_path, monkeypatch, breakout_stacks):
    """A known torch dueling Nature-CNN written in SB2's layout (synthetic file) loads back to the same Q."""
    torch.manual_seed(0)
    ref, target = _TorchDuelingNature(4), _TorchDuelingNature(4)
    params = [np.float32(0.01), *ref.tf_params(), *target.tf_params()]
    path = tmp_path / "BreakoutNoFrameskip-v4.pkl"
    path.write_bytes(_sb2_pickle({}, params, (84, 84, 4), 4, monkeypatch))
    assert "gym" not in sys.modules or sys.modules["gym"] is None or not hasattr(sys.modules["gym"], "spaces")
    player = load_file(str(path), "Breakout")
    assert player.format == "sb2-pkl" and "nature-cnn" in player.policy.details
    nhwc = torch.as_tensor(np.ascontiguousarray(breakout_stacks.transpose(0, 2, 3, 1)))
    with torch.no_grad():
        q_ours = player.policy.net.q_values(nhwc)
        q_ref, q_target = ref(torch.as_tensor(breakout_stacks)), target(torch.as_tensor(breakout_stacks))
    # Same network, but TF's NHWC flatten order sums the 3136 products in another order: float32 rounding.
    torch.testing.assert_close(q_ours, q_ref, rtol=1e-5, atol=1e-5)
    assert not torch.allclose(q_ours, q_target, atol=1e-3), "the online network, not the target copy, is loaded"
    np.testing.assert_array_equal(player.act(breakout_stacks), q_ref.argmax(1).numpy())
    # A layout that is not SB2's DQN is refused, naming the shapes.
    path.write_bytes(_sb2_pickle({}, [np.float32(0.01), *ref.tf_params()[:-2], *target.tf_params()[:-2]],
                                 (84, 84, 4), 4, monkeypatch))
    with pytest.raises(PlayerLoadError, match="not SB2's dueling DQN"):
        load_file(str(path), "Breakout")


class _Payload:
    """Writes a marker file when unpickled by an unrestricted unpickler."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _tamper_zip(src: Path, dst: Path, key: str, payload: _Payload) -> None:
    """Copy an SB3 zip with ``data[key][':serialized:']`` replaced by a payload pickle."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            blob = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(blob)
                data[key][":serialized:"] = base64.b64encode(pickle.dumps(payload)).decode()
                blob = json.dumps(data).encode()
            zout.writestr(item, blob)


@pytest.mark.parametrize("key", ["policy_class", "ep_info_buffer"])
def test_zip_payload_never_runs(tmp_path, key):
    marker = tmp_path / "pwned"
    bad = tmp_path / "bad.zip"
    _tamper_zip(EMBEDDED_DIR / "Breakout.zip", bad, key, _Payload(marker))
    player = load_file(str(bad), "Breakout")  # the plain fields are all a player needs
    assert player.act(np.zeros((2, 4, 84, 84), np.uint8)).shape == (2,)
    assert not marker.exists()
    # The payload is real: SB3's own (pickle) loader, opted into, runs it.
    try:
        load_file(str(bad), "Breakout", trust_pickle=True)
    except PlayerLoadError:
        pass
    assert marker.exists()


def test_pkl_payload_never_runs(tmp_path, monkeypatch):
    marker = tmp_path / "pwned"
    ref = _TorchDuelingNature(4)
    blob = _sb2_pickle({}, [np.float32(0.0), *ref.tf_params(), *ref.tf_params()], (84, 84, 4), 4, monkeypatch,
                       payload=_Payload(marker))
    (tmp_path / "bad.pkl").write_bytes(blob)
    load_file(str(tmp_path / "bad.pkl"), "Breakout")
    assert not marker.exists()
    with pytest.raises(ModuleNotFoundError):  # the payload is real: plain pickle runs it (then misses gym)
        pickle.loads(blob)
    assert marker.exists()


def test_unknown_layout_is_refused_naming_keys(tmp_path):
    with zipfile.ZipFile(EMBEDDED_DIR / "Breakout.zip") as zin, zipfile.ZipFile(tmp_path / "odd.zip", "w") as zout:
        for item in zin.infolist():
            blob = zin.read(item.filename)
            if item.filename == "policy.pth":
                sd = torch.load(io.BytesIO(blob), weights_only=True)
                sd["log_std"] = torch.zeros(4)
                buf = io.BytesIO()
                torch.save(sd, buf)
                blob = buf.getvalue()
            zout.writestr(item, blob)
    with pytest.raises(PlayerLoadError, match=r"odd.zip.*Unrecognised keys: log_std.*player.trust_pickle=true"):
        load_file(str(tmp_path / "odd.zip"), "Breakout")


def test_sha256_pin(tmp_path):
    from bc_lightning.utils import sha256_file

    path = EMBEDDED_DIR / "Breakout.zip"
    digest = sha256_file(path)
    assert load_file(str(path), "Breakout", sha256=digest.upper()).identity == digest[:16]
    with pytest.raises(PlayerLoadError, match=f"has sha256 {digest}, but player.sha256 pins {'0' * 64}"):
        load_file(str(path), "Breakout", sha256="0" * 64)
    rec = player_record(load_embedded("Breakout"))
    assert rec["sha256"] == digest and rec["source"] == "embedded" and rec["format"] == "sb3-zip"


def _payload_checkpoint(tmp_path: Path) -> tuple[Path, Path]:
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.ckpt"
    torch.save({"state_dict": {}, "hyper_parameters": {"model_name": "cnn"}, "x": _Payload(marker)}, path)
    return path, marker


@pytest.mark.slow
def test_checkpoint_with_payload_refused_by_every_entry_point(tmp_path):
    """`train ckpt_path=`, `evaluate` and `synthesize` refuse it: exit 2, one line naming the file."""
    path, marker = _payload_checkpoint(tmp_path)
    runs = {"train": ["experiment=quick", f"ckpt_path={path}"], "evaluate": ["game=Breakout", f"checkpoints=[{path}]"],
            "synthesize": ["game=Breakout", f"ckpt={path}"]}
    procs = {entry: subprocess.Popen([sys.executable, "-m", f"bc_lightning.{entry}", *args,
                                      f"hydra.run.dir={tmp_path / entry}"], cwd=REPO, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for entry, args in runs.items()}  # in parallel: each start is mostly imports
    for entry, proc in procs.items():
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 2, (entry, err[-2000:])
        assert f"Checkpoint {path} carries code" in err, (entry, err[-2000:])
        assert "weights_only=False" not in err + out and "Traceback" not in err, entry
    assert not marker.exists()


def test_random_bytes_checkpoint_message(tmp_path):
    from bc_lightning.checkpoint_io import CheckpointLoadError
    from bc_lightning.models import load_imitator

    bad = tmp_path / "noise.ckpt"
    bad.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(CheckpointLoadError) as e:
        load_imitator(bad)
    assert str(bad) in str(e.value) and "weights_only" not in str(e.value)
