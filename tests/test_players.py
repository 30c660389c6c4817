"""Players: the three sources, SB3 algorithms, bad input, and the shipped players' skill."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hydra.utils import instantiate
from omegaconf import OmegaConf

from bc_lightning.envs import make_sb3_vec_env
from bc_lightning.players import (
    PlayerLoadError,
    RandomPlayer,
    load_embedded,
    load_file,
    load_hub,
    player_record,
)
from bc_lightning.players.sources import EMBEDDED_DIR, embedded_games, embedded_variants, hub_repo
from bc_lightning.players.score import entropy_bits, score_player


# Small forward passes are far faster on one thread on a busy 2-core machine.
pytestmark = pytest.mark.usefixtures("one_torch_thread")

EMBEDDED = [(g, v) for g in embedded_games() for v in embedded_variants(g)]


def _tiered(cases: list[tuple[str, str]], keep) -> list:
    """``cases`` as params, those for which ``keep`` is false marked slow (CI's second tier)."""
    return [pytest.param(g, v, id=f"{g}-{v}", marks=() if keep(i, g, v) else pytest.mark.slow)
            for i, (g, v) in enumerate(cases)]


# The default tier plays Breakout's default player; the other games' and the ladder's rungs run in the slow tier.
@pytest.mark.parametrize(("game", "variant"), _tiered(EMBEDDED, lambda i, g, v: g == "Breakout" and v == "default"))
def test_embedded_player_card_and_play(game, variant):
    """Each shipped player has a complete card, and on fixed seeds (bounded steps) it earns clearly
    more than a random player."""
    import math

    from bc_lightning.evaluation.callback import action_labels
    from bc_lightning.players.sources import embedded_path

    path = embedded_path(game, variant)
    card = json.loads(path.with_suffix(".json").read_text())
    labels = action_labels(game)
    assert card["game"] == game and card["file"] == path.name and card["file_bytes"] == path.stat().st_size
    assert card["algorithm"] and card["steps"] > 0 and card["command"]
    assert card["eval_episodes"] == len(card["scores"]) == len(card["sticky_scores"]) == 10
    n_games = card["eval_episodes"]
    assert card["score_mean"] == pytest.approx(np.mean(card["scores"]))
    assert card["sticky_p"] == 0.25 and card["sticky_score_mean"] == pytest.approx(np.mean(card["sticky_scores"]))
    share = card["action_share"]
    assert list(share) == labels and sum(share.values()) == pytest.approx(1.0) and card["action_steps"] > 0
    assert card["majority_action"] == max(share, key=share.get)
    assert card["majority_action_share"] == pytest.approx(max(share.values()))
    p = np.array([v for v in share.values() if v > 0])
    assert card["action_entropy_bits"] == pytest.approx(float(-(p * np.log2(p)).sum()))
    assert 0.0 <= card["action_entropy_bits"] <= math.log2(len(labels))

    # The same games with the player sampling (player.policy=sample, T = 1).
    smp = card["sampling"]
    assert smp["policy"] == "sample" and smp["temperature"] == 1.0 and len(smp["scores"]) == n_games
    assert smp["score_mean"] == pytest.approx(np.mean(smp["scores"]))
    assert smp["score_se"] == pytest.approx(np.std(smp["scores"]) / math.sqrt(n_games))
    assert list(smp["action_share"]) == labels and smp["majority_action"] == max(smp["action_share"],
                                                                                   key=smp["action_share"].get)

    # The card's own test of skill: mean - 2 SE above the random player's mean + 2 SE. A game's
    # default player must pass it; a ladder rung may honestly sit at random level (an early snapshot).
    n = card["eval_episodes"]
    gap = (card["score_mean"] - 2 * card["score_std"] / math.sqrt(n)) - (
        card["random_score_mean"] + 2 * card["random_score_std"] / math.sqrt(n))
    if variant == "default":
        assert gap > 0, card
    # The card's verdict is its numbers' (floor included), and a failing player carries it when loaded.
    from bc_lightning.players.embed import passes

    ok, why = passes(card)
    assert card["plays_its_game"] == ok and card.get("plays_its_game_note") == (None if ok else why), card

    player = load_embedded(game, variant=variant)
    assert player.fails_skill_test == (None if ok else why)
    assert player.n_actions == {"Breakout": 4, "Pong": 6}.get(game, player.n_actions)
    # Enduro scores only as the race goes on (a game is one day, about 3,300 steps): two whole games.
    episodes, steps = {"Enduro": (2, 3400)}.get(game, (4, 1200))
    ours = score_player(player, game, episodes=episodes, seed=123, max_steps=steps)
    rand = score_player(RandomPlayer(player.n_actions, 123), game, episodes=episodes, seed=123, max_steps=steps)
    margin = min(5.0, (card["score_mean"] - card["random_score_mean"]) / 2)
    if gap > 0:
        assert ours.mean() > rand.mean() + margin, (ours, rand)
    else:  # a rung at random level stays there on other seeds too
        assert ours.mean() < rand.mean() + 5.0, (ours, rand)


def _card(game: str, variant: str) -> dict:
    from bc_lightning.players.sources import embedded_path

    return json.loads(embedded_path(game, variant).with_suffix(".json").read_text())


FP16 = [(g, v) for g, v in EMBEDDED if _card(g, v).get("weights_dtype") == "float16"]


# The default tier replays one fp16 player (10,000+ observations each); the others run in the slow tier.
@pytest.mark.parametrize(("game", "variant"), _tiered(FP16, lambda i, g, v: i == 0))
@pytest.mark.slow
def test_fp16_player_selects_the_fp32_actions_on_its_own_dataset(game, variant):
    """An fp16 player replays the protocol's first 10,000+ observations of its own dataset and
    selects, at every one, the action its float32 weights selected (the hash the card recorded
    when both were at hand). Trajectories follow from the actions, so equal hashes mean equal
    actions throughout."""
    from bc_lightning.players.half_precision import MIN_OBSERVATIONS, actions_sha256, protocol_actions, weights_dtype
    from bc_lightning.players.sources import embedded_path

    card = _card(game, variant)
    check = card["fp16_check"]
    assert weights_dtype(embedded_path(game, variant)) == "float16"
    assert check["observations"] >= MIN_OBSERVATIONS and check["agreeing"] == check["observations"]
    selected, _, n = protocol_actions(load_embedded(game, variant), game, trajectories=check["trajectories"])
    assert n == check["trajectories"] and len(selected) == check["observations"]
    assert actions_sha256(selected) == check["fp32_selected_sha256"]


def test_entropy_bits_of_one_action_is_plus_zero():
    """A player that only ever selects one action has entropy 0.0, not -0.0 (which prints "-0.00")."""
    assert str(entropy_bits(np.array([7, 0, 0]))) == "0.0"
    assert entropy_bits(np.array([1, 1, 2])) == pytest.approx(1.5)


def test_embedded_files_fit_the_package_budget():
    """The embedded players stay within 64 MiB (fp16 where it changes no action), and with the
    shipped imitators (bc_lightning/models/embedded) the package's files within 68 MiB."""
    from bc_lightning.models.shipped import EMBEDDED_IMITATORS_DIR

    players = sum(p.stat().st_size for p in EMBEDDED_DIR.iterdir())
    imitators = sum(p.stat().st_size for p in EMBEDDED_IMITATORS_DIR.iterdir())
    assert players <= 64 * 2**20, f"players {players / 2**20:.1f} MiB"
    assert players + imitators <= 68 * 2**20, f"players and imitators {(players + imitators) / 2**20:.1f} MiB"


def test_halving_keeps_shared_weights_shared_and_actions(tmp_path):
    """fp16 storage: half the bytes, PPO's shared extractor stored once, same greedy actions on
    real Breakout stacks as the float32 file; the loader computes in float32."""
    from bc_lightning.players.half_precision import halve_weights, protocol_actions, weights_dtype

    src = EMBEDDED_DIR / "Breakout.zip"
    dst = tmp_path / "Breakout-half.zip"
    assert halve_weights(src, dst) > 0
    assert weights_dtype(src) == "float32" and weights_dtype(dst) == "float16"
    assert dst.stat().st_size < 0.6 * src.stat().st_size
    half = load_file(str(dst), "Breakout")
    assert next(half.policy.net.parameters()).dtype == __import__("torch").float32
    full = load_file(str(src), "Breakout")
    selected, seen, n = protocol_actions(full, "Breakout", trajectories=3, observer=half, n_envs=3)
    assert n == 3 and len(selected) > 100 and np.array_equal(selected, seen)
    with zipfile.ZipFile(dst) as z:
        assert "policy.optimizer.pth" not in z.namelist()


def test_embedded_variants_select_and_unknown_fails(tmp_path, monkeypatch):
    """player.variant picks <Game>-<variant>.zip; an unknown one fails in one line listing the variants."""
    import shutil

    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.players import sources

    for name in ("Breakout.zip", "Breakout.json"):
        (tmp_path / name).symlink_to(EMBEDDED_DIR / name)
    shutil.copy(EMBEDDED_DIR / "Breakout.zip", tmp_path / "Breakout-alt.zip")
    (tmp_path / "Breakout-alt.json").write_text("{}")
    monkeypatch.setattr(sources, "EMBEDDED_DIR", tmp_path)
    assert embedded_variants("Breakout") == ["default", "alt"] and embedded_games() == ["Breakout"]
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=["game=Breakout", "player.variant=alt"])
        default = compose("train", overrides=["game=Breakout"])
    alt = instantiate(cfg.player)
    assert alt.name == "embedded-Breakout-alt" and alt.path == tmp_path / "Breakout-alt.zip"
    assert instantiate(default.player).name == "embedded-ppo-Breakout"
    with pytest.raises(PlayerLoadError) as e:
        load_embedded("Breakout", variant="nope")
    msg = str(e.value)
    assert "\n" not in msg and "'nope'" in msg and "default, alt" in msg


def test_default_player_config_is_embedded():
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=["game=Breakout"])
        pong = compose("train", overrides=["game=Pong"])
    assert cfg.player._target_.endswith("load_embedded")
    player = instantiate(cfg.player)
    assert player.n_actions == 4
    assert set(embedded_games()) >= {"Breakout", "Pong"}
    assert instantiate(pong.player).n_actions == 6


def _save(algo_cls, path, **kw):
    venv = make_sb3_vec_env("Breakout", 1, 0)
    model = algo_cls("CnnPolicy", venv, device="cpu", **kw)
    model.save(path)
    venv.close()
    return path


@pytest.mark.parametrize("algo", ["DQN", "A2C", "PPO", "QRDQN"])
def test_file_player_any_sb3_algorithm(tmp_path, algo):
    import sb3_contrib
    import stable_baselines3 as sb3

    cls = getattr(sb3, algo, None) or getattr(sb3_contrib, algo)
    kw = {"buffer_size": 100} if algo in ("DQN", "QRDQN") else {}
    path = _save(cls, tmp_path / f"{algo}.zip", **kw)
    player = load_file(str(path), "Breakout")
    obs = np.random.default_rng(0).integers(0, 255, (5, 4, 84, 84), dtype=np.uint8)
    a = player.act(obs)
    assert a.shape == (5,) and a.dtype == np.int64 and (a >= 0).all() and (a < 4).all()
    assert np.array_equal(a, player.act(obs)), "greedy means deterministic"


def test_wrong_action_count_names_both(tmp_path):
    with pytest.raises(PlayerLoadError, match=r"emits 4 actions, but Pong has 6") as e:
        load_file(str(EMBEDDED_DIR / "Breakout.zip"), "Pong")
    assert "<zip of a Pong agent>" in str(e.value) and "{game}" not in str(e.value)


def test_wrong_observation_space_refused(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", gym.make("CartPole-v1"), device="cpu")
    model.save(tmp_path / "cartpole.zip")
    with pytest.raises(PlayerLoadError, match=r"expects observations of shape \(4,\)|action space"):
        load_file(str(tmp_path / "cartpole.zip"), "Breakout")


def test_missing_and_corrupt_zip_name_the_file(tmp_path):
    with pytest.raises(PlayerLoadError, match="nothere.zip: no such file"):
        load_file(str(tmp_path / "nothere.zip"), "Breakout")
    bad = tmp_path / "truncated.zip"
    bad.write_bytes((EMBEDDED_DIR / "Breakout.zip").read_bytes()[:100_000])
    with pytest.raises(PlayerLoadError, match="truncated.zip"):
        load_file(str(bad), "Breakout")
    notsb3 = tmp_path / "other.zip"
    with zipfile.ZipFile(notsb3, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(PlayerLoadError, match="other.zip is not an SB3 model zip"):
        load_file(str(notsb3), "Breakout")


def test_hub_offline_fails_fast_with_alternatives(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(PlayerLoadError) as e:
        load_hub("Breakout", cache_dir=str(tmp_path / "empty"))
    assert "player=file" in str(e.value) and "player=embedded" in str(e.value)


def test_hub_unreachable_without_the_offline_flag_fails_at_once(tmp_path, monkeypatch):
    """No HF_HUB_OFFLINE, no network: one quick probe, not the download client's retries; the
    message offers only the players that exist for the game."""
    import time

    from bc_lightning.players import sources

    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.setenv("HF_ENDPOINT", "http://127.0.0.1:9")  # the discard port: refused at once
    t0 = time.monotonic()
    with pytest.raises(PlayerLoadError, match="cannot be reached") as e:
        load_hub("Breakout", cache_dir=str(tmp_path / "empty"))
    assert time.monotonic() - t0 < 3.0
    assert "player=embedded" in str(e.value)
    monkeypatch.setattr(sources, "embedded_games", lambda: [])
    with pytest.raises(PlayerLoadError) as e:
        load_hub("Breakout", cache_dir=str(tmp_path / "empty"))
    assert "player=embedded" not in str(e.value) and "player=file" in str(e.value)


def test_hub_player_from_local_cache_in_hub_layout(tmp_path, monkeypatch):
    """A zip laid out as huggingface_hub caches it loads through player=hub, with no network."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    repo_id, filename = hub_repo("Breakout")
    repo_dir = tmp_path / "hub" / ("models--" + repo_id.replace("/", "--"))
    rev = "0123456789abcdef0123456789abcdef01234567"
    snap = repo_dir / "snapshots" / rev
    snap.mkdir(parents=True)
    (repo_dir / "refs").mkdir()
    (repo_dir / "refs" / "main").write_text(rev)
    from stable_baselines3 import DQN

    _save(DQN, snap / filename, buffer_size=100)
    cfg = OmegaConf.create({"_target_": "bc_lightning.players.load_hub", "game": "Breakout",
                            "cache_dir": str(tmp_path / "hub")})
    player = instantiate(cfg)
    assert player.n_actions == 4 and player.algo == "dqn"
    assert player.revision == rev and player_record(player)["revision"] == rev  # recorded in results


@pytest.mark.slow
def test_player_command_trains_resumes_and_reproduces_its_card(tmp_path):
    """`python -m bc_lightning.player` on a tiny budget: zip without optimizer, card, resume, re-score."""
    import json
    import zipfile

    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.players.ppo_training import train_player

    def cfg(*extra):
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            return compose("train_player", overrides=[
                "game=Breakout", f"out_dir={tmp_path}", "checkpoint_every=64", "ppo.n_envs=2", "ppo.n_steps=32",
                "ppo.batch_size=32", "ppo.n_epochs=1", "eval_episodes=2", "torch_threads=1", *extra])

    card = train_player(cfg("steps=128"))
    assert card["steps"] == 128 and card["game"] == "Breakout"
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["ppo_128_steps.zip", "ppo_64_steps.zip"]
    with zipfile.ZipFile(tmp_path / "Breakout.zip") as z:
        assert "policy.optimizer.pth" not in z.namelist() and "policy.pth" in z.namelist()
    assert json.loads((tmp_path / "Breakout.json").read_text())["score_mean"] == card["score_mean"]

    # A second invocation resumes from the latest checkpoint and records both segments. The resume
    # reads weights only: a payload planted in the checkpoint's pickled entries never runs.
    import base64
    import pickle

    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (Path.touch, (marker,))

    ckpt = tmp_path / "checkpoints" / "ppo_128_steps.zip"
    with zipfile.ZipFile(ckpt) as z:
        members = {i.filename: z.read(i.filename) for i in z.infolist()}
    data = json.loads(members["data"])
    data["ep_info_buffer"][":serialized:"] = base64.b64encode(pickle.dumps(Payload())).decode()
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(ckpt, "w") as z:
        for name, blob in members.items():
            z.writestr(name, blob)
    card = train_player(cfg("steps=192"))
    assert not marker.exists()
    assert card["steps"] == 192
    segments = [(h["event"], h["steps"]) for h in card["history"] if h["event"] != "checkpoint"]
    assert segments == [("start", 0), ("end", 128), ("start", 128), ("end", 192)]
    # Each checkpoint is noted with the run's wall time so far, which a snapshot shipped later states.
    marks = [h for h in card["history"] if h["event"] == "checkpoint"]
    assert [h["steps"] for h in marks] == [64, 128, 192] and all(h["wall_time_s"] > 0 for h in marks)
    assert marks[0]["wall_time_s"] <= marks[1]["wall_time_s"] <= marks[2]["wall_time_s"]

    again = train_player(cfg("evaluate_only=true"))
    assert again["scores"] == card["scores"] and again["random_score_mean"] == card["random_score_mean"]


@pytest.mark.slow
def test_stop_at_ends_a_segment_on_a_checkpoint_and_keeps_the_full_schedule(tmp_path):
    """stop_at: the segment ends on its checkpoint with no final zip (so the run is not "done"),
    the learning rate there is the one of the full `steps` schedule, and the same command without
    stop_at resumes to the end. The first segment runs with bf16 updates, which leave every
    stored tensor float32."""
    import torch
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.players.ppo_training import train_player
    from bc_lightning.players.sb3_zip import read_member_weights

    def cfg(*extra):
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            return compose("train_player", overrides=[
                "game=Breakout", f"out_dir={tmp_path}", "checkpoint_every=64", "ppo.n_envs=2", "ppo.n_steps=32",
                "ppo.batch_size=32", "ppo.n_epochs=1", "eval_episodes=1", "torch_threads=1", "steps=256", *extra])

    out = train_player(cfg("stop_at=128", "precision=bf16"))
    assert out["stopped_at"] == 128 and out["steps"] == 128 and out["schedule_steps"] == 256
    assert not (tmp_path / "Breakout.zip").exists()
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["ppo_128_steps.zip", "ppo_64_steps.zip"]
    # The last update before 128 steps ran at progress 1 - 64/256 of the 256-step schedule (lin_2.5e-4),
    # not of a 128-step one (which would give 1 - 64/128).
    opt = read_member_weights(tmp_path / "checkpoints" / "ppo_128_steps.zip", "policy.optimizer.pth")
    assert opt["param_groups"][0]["lr"] == pytest.approx(2.5e-4 * (1 - 64 / 256))
    # precision=bf16 autocasts the updates only: weights and optimizer state stay float32.
    weights = read_member_weights(tmp_path / "checkpoints" / "ppo_128_steps.zip", "policy.pth")
    assert {v.dtype for v in weights.values()} == {torch.float32}
    assert {v.dtype for st in opt["state"].values() for v in st.values() if v.dim()} == {torch.float32}
    assert train_player(cfg("stop_at=128"))["steps"] == 128  # already there: nothing is trained or recorded
    card = train_player(cfg())
    assert card["steps"] == 256 and (tmp_path / "Breakout.zip").is_file()
    segments = [(h["event"], h["steps"]) for h in card["history"] if h["event"] != "checkpoint"]
    assert segments == [("start", 0), ("end", 128), ("start", 128), ("end", 256)]


@pytest.mark.slow
def test_subprocess_envs_train_the_same_player_as_in_process_envs(tmp_path):
    """subprocess_envs=true only moves the games into worker processes: the checkpoint's weights
    and the run's counters are bit-identical to an in-process training of the same config."""
    import torch
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.players.ppo_training import train_player
    from bc_lightning.players.sb3_zip import read_member_weights, read_sb3_zip

    def run(out, *extra):
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            cfg = compose("train_player", overrides=[
                "game=MsPacman", f"out_dir={out}", "checkpoint_every=128", "ppo.n_envs=2", "ppo.n_steps=32",
                "ppo.batch_size=32", "ppo.n_epochs=1", "torch_threads=1", "steps=256", "stop_at=128",
                "device=cpu", *extra])
        train_player(cfg)
        return out / "checkpoints" / "ppo_128_steps.zip"

    inproc, workers = run(tmp_path / "a"), run(tmp_path / "b", "subprocess_envs=true")
    wa, wb = read_member_weights(inproc, "policy.pth"), read_member_weights(workers, "policy.pth")
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    for key in ("num_timesteps", "_n_updates", "_episode_num"):
        assert read_sb3_zip(inproc).data[key] == read_sb3_zip(workers).data[key]
    start = [json.loads(line) for line in (tmp_path / "b" / "history.jsonl").read_text().splitlines()][0]
    assert start["event"] == "start" and start["device"] == "cpu"


@pytest.mark.slow
def test_value_based_player_survives_sigkill_resumes_with_a_refill_and_reproduces_its_card(tmp_path):
    """algo=qrdqn on real MsPacman, a few hundred steps: SIGKILLed after its 200-step checkpoint,
    the same command resumes from it (online and target networks, optimizer, counters, epsilon),
    refills the buffer before any update and records that refill; the card re-scores exactly."""
    import os
    import signal
    import subprocess
    import sys
    import time

    import torch
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.players.ppo_training import load_checkpoint_weights, train_player
    from bc_lightning.players.sb3_zip import read_sb3_zip
    from bc_lightning.players.value_training import build_value_model, finish_checkpoint_step

    args = ["game=MsPacman", "algo=qrdqn", f"out_dir={tmp_path}", "checkpoint_every=100", "steps=400",
            "qrdqn.buffer_size=1000", "qrdqn.learning_starts=50", "qrdqn.refill_steps=60",
            "qrdqn.target_update_interval=100", "qrdqn.exploration_steps=200", "qrdqn.n_quantiles=8",
            "eval_episodes=1", "torch_threads=1", "log_every=100"]
    ckpt = tmp_path / "checkpoints" / "qrdqn_200_steps.zip"
    proc = subprocess.Popen([sys.executable, "-m", "bc_lightning.player", *args, f"hydra.run.dir={tmp_path}/logs"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.time() + 240
    while not ckpt.is_file() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(0.5)  # let the zip's writer finish; the next checkpoint is 100 steps (seconds) away
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert ckpt.is_file() and not (tmp_path / "MsPacman.zip").exists()
    z = read_sb3_zip(ckpt)
    assert any(k.startswith("quantile_net_target.") for k in z.state_dict) and z.has_optimizer
    # Saved within step 200, before its epsilon update: epsilon of step 199 on the 200-step decay to 0.01.
    assert z.data["num_timesteps"] == 200 and z.data["exploration_rate"] == pytest.approx(1 - 0.99 * 199 / 200)

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train_player", overrides=args)
    # What a resume restores: the checkpoint's networks and counters, then the step it interrupted
    # (its target copy: 200 is a multiple of target_update_interval=100).
    from bc_lightning.envs import make_sb3_vec_env

    venv = make_sb3_vec_env("MsPacman", 1, 0)
    model = build_value_model("qrdqn", cfg.qrdqn, venv, 0, 400)
    load_checkpoint_weights(model, ckpt)
    finish_checkpoint_step(model)
    venv.close()
    assert model.num_timesteps == 200 and model._n_calls == 200
    online, target = model.quantile_net.state_dict(), model.quantile_net_target.state_dict()
    assert all(torch.equal(online[k], target[k]) for k in online)

    last = sorted((tmp_path / "checkpoints").glob("qrdqn_*_steps.zip"))
    card = train_player(cfg)
    assert card["steps"] == 400 and card["algo"] == "qrdqn" and card["algorithm"].startswith("QR-DQN")
    assert card["hyperparameters"]["buffer_size"] == 1000 and card["peak_rss_mb"] > 0
    events = [h["event"] for h in card["history"]]
    resumed_at = max(int(p.stem.split("_")[1]) for p in last)
    refill = next(h for h in card["history"] if h["event"] == "refill")
    assert refill["from_steps"] == resumed_at and refill["to_steps"] == resumed_at + 60
    assert events.count("start") == 2 and events[-1] == "end" and events.index("refill") > 1
    # No update during the refill: one update every 4 steps from to_steps (260, 264, ..., 400) on.
    final = read_sb3_zip(tmp_path / "MsPacman_with_optimizer.zip").data
    before = read_sb3_zip(tmp_path / "checkpoints" / f"qrdqn_{resumed_at}_steps.zip").data["_n_updates"]
    assert final["_n_updates"] - before == (400 - (resumed_at + 60)) // 4 + 1

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        again = train_player(compose("train_player", overrides=[*args, "evaluate_only=true"]))
    assert again["scores"] == card["scores"] and again["sticky_scores"] == card["sticky_scores"]

    # What ships (embed's playing_copy): no optimizer and no target network, the same greedy actions.
    import zipfile

    from bc_lightning.players.embed import playing_copy
    from bc_lightning.players.loader import load_player
    from bc_lightning.players.sb3_zip import load_weights

    src, shipped = tmp_path / "MsPacman_with_optimizer.zip", tmp_path / "shipped.zip"
    assert playing_copy(src, shipped) == 10  # quantile_net_target's 10 tensors
    with zipfile.ZipFile(shipped) as z:
        assert "policy.optimizer.pth" not in z.namelist()
        keys = load_weights(z.read("policy.pth"), "policy.pth", shipped)
    assert keys and not any("_target." in k for k in keys)
    assert shipped.stat().st_size < 0.6 * (tmp_path / "MsPacman.zip").stat().st_size
    obs = np.random.default_rng(0).integers(0, 256, (16, 4, 84, 84), dtype=np.uint8)
    np.testing.assert_array_equal(load_player(shipped, "MsPacman").act(obs), load_player(src, "MsPacman").act(obs))


@pytest.mark.slow
def test_shipping_a_snapshot_states_its_cost_and_refuses_one_that_does_not_play(tmp_path, monkeypatch):
    """players.embed: a checkpoint ships with the run's record, its wall time, the training curve
    and the shipped file's own card; a player below its floor ships only with --keep-failing,
    labelled so in its card."""
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.players import sources
    from bc_lightning.players.embed import passes, run_card, ship
    from bc_lightning.players.ppo_training import train_player

    run = tmp_path / "run"
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train_player", overrides=[
            "game=Breakout", f"out_dir={run}", "checkpoint_every=64", "ppo.n_envs=2", "ppo.n_steps=32",
            "ppo.batch_size=32", "ppo.n_epochs=1", "eval_episodes=2", "torch_threads=1", "steps=128",
            f"hydra.run.dir={run}/logs"])
    train_player(cfg)
    (run / "logs" / ".hydra").mkdir(parents=True)
    from omegaconf import OmegaConf

    (run / "logs" / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    monkeypatch.setattr(sources, "EMBEDDED_DIR", tmp_path / "embedded")
    (tmp_path / "embedded").mkdir()
    src, card = run_card(run, "Breakout", 64)
    assert src.name == "ppo_64_steps.zip" and card["steps"] == 64 and card["seed"] == 0
    assert card["wall_time_note"] == "recorded with the checkpoint" and card["wall_time_s"] > 0
    assert card["hyperparameters"]["n_envs"] == 2 and card["history"][0]["event"] == "start"
    from bc_lightning.players import embed

    monkeypatch.setitem(embed.FLOORS, "Breakout", 1000)  # far above what 64 steps of PPO can reach
    with pytest.raises(SystemExit, match="does not ship"):
        ship(src, "Breakout", dict(card), variant="tiny", episodes=2, fp16=False)
    assert not (tmp_path / "embedded" / "Breakout-tiny.zip").exists()
    shipped = ship(src, "Breakout", dict(card), variant="tiny", episodes=2, fp16=False, keep_failing=True)
    assert shipped["plays_its_game"] is False and "floor 1000" in shipped["plays_its_game_note"]
    assert passes(shipped) == (False, shipped["plays_its_game_note"])
    on_disk = json.loads((tmp_path / "embedded" / "Breakout-tiny.json").read_text())
    assert on_disk == shipped and on_disk["weights_dtype"] == "float32" and on_disk["variant"] == "tiny"
    assert load_embedded("Breakout", variant="tiny").n_actions == 4


def test_random_scores_are_played_once_per_game_and_seed():
    """The card's random baseline is cached per (game, episodes, seed): scoring every checkpoint of
    a run replays it once, and it equals the random player scored afresh."""
    from bc_lightning.players.ppo_training import random_scores

    first = random_scores("Breakout", 2, 7)
    assert random_scores("Breakout", 2, 7) is first and not first.flags.writeable
    fresh = score_player(RandomPlayer(4, 7), "Breakout", episodes=2, seed=7)
    assert first.tolist() == fresh.tolist()
