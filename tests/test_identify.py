"""Who is playing? Likelihoods, calibration, the roster, the identify app and the clone at the controls."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from bc_lightning.env_rules import EnvRules
from bc_lightning import conf_dir

from .test_train import DATA, cache  # noqa: F401 - the shared fixture

REPO = Path(__file__).resolve().parents[1]

# Tiny real budget: the data tests' protocol, 1 epoch of a few batches, a few held-out trajectories.
TINY = [*DATA, "experiment=quick", "torch_threads=1", "data.workers=0", "callbacks.progress_bar=null",
        "trainer.limit_train_batches=20", "trainer.limit_val_batches=5", "eval.heldout.max_steps=400",
        "eval.interpolatory.max_steps=300", "identify.n_envs=6", "identify.workers=0"]


def _cfg(out: Path, cache_dir: Path, *overrides: str):
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        return compose("identify", overrides=[f"paths.output_dir={out}", f"paths.cache_dir={cache_dir}", *TINY, *overrides])


# ------------------------------------------------------------------------------------- units
def test_sticky_mixture_on_a_hand_made_sequence():
    from bc_lightning.identification.likelihood import selected_loglik, sticky_loglik

    pi = np.array([[0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.5, 0.25, 0.25], [0.2, 0.2, 0.6]])
    taken = np.array([0, 0, 1, 1])
    p = 0.25
    # step 0: nothing to repeat -> pi; step 1: repeat of 0 -> p + (1-p) pi; step 2: a switch -> (1-p) pi; step 3: repeat.
    want = np.log([0.7, p + (1 - p) * 0.1, (1 - p) * 0.25, p + (1 - p) * 0.2])
    np.testing.assert_allclose(sticky_loglik(np.log(pi), taken, p), want, rtol=1e-12)
    # After a random start phase the unseen previous action is uniform over the 3 actions ...
    np.testing.assert_allclose(sticky_loglik(np.log(pi), taken, p, previous_known=True)[0], np.log(p / 3 + (1 - p) * 0.7))
    # ... and a known previous action is used as such.
    np.testing.assert_allclose(sticky_loglik(np.log(pi), taken, p, previous=0)[0], np.log(p + (1 - p) * 0.7))
    np.testing.assert_allclose(sticky_loglik(np.log(pi), taken, p, previous=2)[0], np.log((1 - p) * 0.7))
    # Without sticky actions the mixture is the plain likelihood of the taken actions.
    np.testing.assert_allclose(sticky_loglik(np.log(pi), taken, 0.0), selected_loglik(np.log(pi), taken), rtol=1e-12)


def test_prefix_scores_and_tied_identification():
    from bc_lightning.identification.likelihood import identification, prefix_scores

    s = prefix_scores(np.array([-1.0, -2.0, -3.0]), [1, 2, 5])
    assert s == {1: -1.0, 2: -3.0, 5: -6.0, "full": -6.0}
    acc, conf = identification(np.array([[0.0, -1.0], [-2.0, -1.0], [-1.0, -1.0]]), np.array([0, 1, 1]))
    assert acc == pytest.approx((1 + 1 + 0.5) / 3)
    np.testing.assert_allclose(conf, [[1, 0], [0.5, 1.5]])
    # K identical clones: exactly chance.
    acc, _ = identification(np.zeros((12, 4)), np.arange(12) % 4)
    assert acc == pytest.approx(0.25)


def test_temperature_scaling_recovers_a_known_temperature():
    from bc_lightning.identification.calibration import fit_temperature, log_softmax, nll

    rng = np.random.default_rng(0)
    z = rng.normal(0, 4, size=(20_000, 4))
    p = np.exp(log_softmax(z / 2.5))
    y = (p.cumsum(1) > rng.random((len(z), 1))).argmax(1)
    t = fit_temperature(z, y)
    assert t == pytest.approx(2.5, rel=0.05)
    assert nll(z, y, t) < nll(z, y, 1.0)
    assert fit_temperature(z[:0], y[:0]) == 1.0


def test_roster_specs_names_and_errors(tmp_path):
    from bc_lightning.identification.roster import RosterError, StateRandomPlayer, parse_roster

    r = parse_roster(["embedded", "random", "random:3", f"file:{tmp_path}/ppo_50000_steps.zip", "embedded",
                      {"spec": "random:4", "name": "noisy"}], "Breakout", 4)
    assert [e.name for e in r] == ["embedded", "random", "random-3", "ppo_50000_steps", "embedded_2", "noisy"]
    assert r[3].config == {"_target_": "bc_lightning.players.load_file", "path": f"{tmp_path}/ppo_50000_steps.zip",
                           "game": "Breakout"}
    v = parse_roster(["embedded", "embedded:ppo-s1-100k"], "Breakout", 4)[1]
    assert (v.name, v.config["variant"]) == ("ppo-s1-100k", "ppo-s1-100k")
    with pytest.raises(RosterError, match=r"'bogus:1' is not understood; use embedded, embedded:<variant>, hub, random"):
        parse_roster(["embedded", "bogus:1"], "Breakout", 4)
    with pytest.raises(RosterError, match="at least two players"):
        parse_roster(["embedded"], "Breakout", 4)
    # The random player is a function of the observation: batching cannot change a trajectory.
    rp = StateRandomPlayer(4, seed=1)
    obs = np.random.default_rng(0).integers(0, 255, size=(64, 4, 84, 84), dtype=np.uint8)
    a = rp.act(obs)
    assert np.array_equal(a, np.concatenate([rp.act(obs[:7]), rp.act(obs[7:])]))
    assert set(a.tolist()) == {0, 1, 2, 3} and not np.array_equal(a, StateRandomPlayer(4, seed=2).act(obs))
    assert StateRandomPlayer(4, 1).identity != StateRandomPlayer(4, 2).identity


# ------------------------------------------------------------------------ the clone drives
@pytest.mark.slow
def test_imitator_driver_with_the_player_as_its_own_imitator(breakout_player, tmp_path):
    from bc_lightning.evaluation.algorithm1 import Condition, PlayerAsImitator, evaluate
    from bc_lightning.report import write_report

    cond = Condition(name="interpolatory", episodes=3, conditions=((0, 2), (20, 1)), seed=4242, rules=EnvRules(max_steps=150))
    own = evaluate(breakout_player, {"x": PlayerAsImitator(breakout_player)}, "Breakout", cond, n_envs=3)["x"]
    res = evaluate(breakout_player, {"self": PlayerAsImitator(breakout_player)}, "Breakout", cond, n_envs=3,
                   driver="imitator", full_games=1)["self"]
    assert res["mean"] == 1.0 and res["nonrepeated_mean"] == 1.0 and res["driver"] == "imitator"
    s = res["clone_score"]
    assert s["first_life_mean"] == s["player_first_life_mean"] == own["player_score_mean"]
    assert s["full_game_mean"] == s["player_full_game_mean"] and s["full_games"] == 1
    assert [r["clone_score"] for r in res["per_episode"]] == [r["player_score"] for r in own["per_episode"]]
    conf = np.array(res["confusion"])
    assert conf.trace() == conf.sum() == res["steps"] == own["steps"]
    with pytest.raises(ValueError, match="eval.driver must be 'player' or 'imitator'"):
        evaluate(breakout_player, {}, "Breakout", cond, driver="clone")
    # results.json carries clone_score; the report puts it in its own column, Algorithm 1's row untouched.
    from bc_lightning.evaluation.algorithm1 import summary_row
    from bc_lightning.results_format import write_results_json

    # One evaluation with the player driving (Algorithm 1) and one with the clone driving, of the same weights.
    for sub, r in (("player_drives", own), ("clone_drives", res)):
        (tmp_path / sub).mkdir()
        write_results_json(tmp_path / sub / "results.json", {"game": "Breakout", "player": {"name": "p"}, "imitators": {
            "cnn": {"model": "cnn", "weights": "best", "interpolatory": summary_row(r)}}})
    text = write_report(tmp_path)[0].read_text()
    assert "Clone score vs player (first life / full game)" in text
    want = f"{s['first_life_mean']:.1f} vs {s['player_first_life_mean']:.1f} / {s['full_game_mean']:.1f} vs"
    # The row's accuracy is Algorithm 1's (the player drove: 100%), never the clone-driven agreement.
    assert want in text and "| Breakout | cnn | best | 100.0" in text


@pytest.mark.usefixtures("one_torch_thread")
@pytest.mark.slow
def test_a_sampling_clone_drives_the_same_whatever_the_batch_or_global_rng(breakout_player):
    """A Combined VAE at the controls samples z from (episode seed, step, name) alone: the same
    episodes, agreement and clone scores with 2 or 3 envs, whatever torch's global RNG holds."""
    import torch

    from bc_lightning.evaluation.algorithm1 import Condition, ImitatorAsPlayer, evaluate
    from bc_lightning.models import CombinedVAE

    torch.manual_seed(0)
    vae = CombinedVAE(4, "Breakout").eval()
    assert vae.noise_dim > 0
    cond = Condition(name="interpolatory", episodes=3, conditions=((0, 2), (20, 1)), seed=4242, rules=EnvRules(max_steps=60))
    runs = []
    for n_envs, rng_seed in ((3, 1), (2, 99)):
        torch.manual_seed(rng_seed)
        r = evaluate(breakout_player, {"vae": vae}, "Breakout", cond, n_envs=n_envs, driver="imitator",
                     full_games=2)["vae"]
        runs.append((r["mean"], r["confusion"], r["clone_score"], [e["steps"] for e in r["per_episode"]]))
    assert runs[0] == runs[1]
    with pytest.raises(ValueError, match="samples z"):
        ImitatorAsPlayer(vae, "vae").act(np.zeros((1, 4, 84, 84), np.uint8))


def test_protocol_deviation_names_the_imitator_driver():
    from bc_lightning.paper import protocol_deviations

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        base = protocol_deviations(compose("evaluate"))
        assert not any("driver" in x for x in base)  # the embedded player is named; the driver is not
        assert protocol_deviations(compose("evaluate", overrides=["eval.driver=imitator"])) == [
            "the imitator drives, the player observes (eval.driver=imitator)", *base]


# -------------------------------------------------------------------------- the identify app
@pytest.fixture(scope="module")
def trained_vs_random(tmp_path_factory, cache):  # noqa: F811
    from bc_lightning.identify import identify

    out = tmp_path_factory.mktemp("identify_two")
    res = identify(_cfg(out, cache.parent, "players=[embedded,random]", "eval.heldout.episodes=4",
                        "eval.interpolatory.episodes=2", "identify.pooled_vae=true"))
    return out, res


@pytest.mark.slow
def test_a_trained_and_a_random_player_are_told_apart(trained_vs_random):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out, res = trained_vs_random
    assert res["K"] == 2 and res["heldout"]["trajectories"] == 8
    for m in ("clone_selected", "clone_taken"):
        assert res["accuracy"][m]["full"] == 1.0, m
    np.testing.assert_array_equal(res["confusion_full"]["clone_selected"], [[4, 0], [0, 4]])
    cross = np.array(res["cross_imitation"]["matrix"])
    assert cross.shape == (2, 2) and ((0 <= cross) & (cross <= 1)).all()
    for p in res["players"]:
        assert p["temperature"] > 0 and p["val_nll_scaled"] <= p["val_nll_raw"] + 1e-9
    # Held-out seeds are disjoint from every training seed (checked before play) and per player.
    assert res["players"][0]["heldout_dataset"] != res["players"][1]["heldout_dataset"]
    saved = json.loads((out / "identify.json").read_text())
    assert saved["accuracy"] == res["accuracy"] and "epochs 1 (paper 20)" in saved["label"]
    for f in ("identify.md", "accuracy.csv", "accuracy.png", "confusion.png", "cross_imitation.png"):
        assert (out / f).is_file(), f
    assert "| chance 1/K |" in (out / "identify.md").read_text()
    ea = EventAccumulator(str(out / "tensorboard" / "Breakout_identify"), size_guidance={"images": 0, "scalars": 0})
    ea.Reload()
    assert {"identify/accuracy_vs_length", "identify/confusion_full", "identify/cross_imitation"} <= set(ea.Tags()["images"])
    steps = [e.step for e in ea.Scalars("identify/clone_selected/acc_at_length")]
    assert steps == [1, 5, 10, 25, 50, 100]
    assert Path(res["pooled_vae"]["checkpoint"]).is_file()
    assert res["pooled_vae"]["train_samples"] == sum(p["train_samples"] for p in res["players"])


@pytest.mark.slow
def test_copies_of_one_player_score_near_chance(tmp_path, cache):  # noqa: F811
    from bc_lightning.identify import identify

    k, per = 3, 12
    cfg = _cfg(tmp_path, cache.parent, "players=[embedded,embedded,embedded]", f"eval.heldout.episodes={per}",
               "identify.cross_imitation=false")
    res = identify(cfg)
    n = k * per
    acc = res["accuracy"]["clone_selected"]["full"]
    # Binomial tolerance around chance (3 standard deviations of n trials at p = 1/K).
    assert abs(acc - 1 / k) <= 3 * math.sqrt((1 / k) * (1 - 1 / k) / n), acc
    assert [p["name"] for p in res["players"]] == ["embedded", "embedded_2", "embedded_3"]
    # Fixed seed: the very same number again (clones and held-out data are reused, scores recomputed).
    assert identify(cfg)["accuracy"] == res["accuracy"]


@pytest.mark.slow
def test_identify_cli_refuses_a_missing_player_file_in_one_line(tmp_path):
    cmd = [sys.executable, "-m", "bc_lightning.identify", f"players=[embedded,file:{tmp_path}/nope.zip]",
           f"hydra.run.dir={tmp_path}/run", f"paths.cache_dir={tmp_path}/cache"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 2, r.stderr[-2000:]
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "nope.zip: no such file" in err[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "cache" / "datasets").exists(), "refused before any data was generated"


@pytest.mark.slow
def test_players_notebook_executes(trained_vs_random, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    out, _ = trained_vs_random
    monkeypatch.setenv("BC_IDENTIFY", str(out))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    book = nbformat.read(REPO / "notebooks" / "04_players.ipynb", as_version=4)
    assert all(not c.get("outputs") for c in book.cells if c.cell_type == "code"), "stored without outputs"
    NotebookClient(book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(REPO)}}).execute()
    printed = "".join(o.get("text", "") for c in book.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "no pooled Combined VAE" not in printed and "no cross-imitation" not in printed


def test_a_roster_may_hold_one_network_in_several_modes():
    from hydra.utils import instantiate

    from bc_lightning.identification.roster import RosterError, parse_roster

    roster = parse_roster(["embedded", "embedded@sample", "embedded@sample:0.5", "embedded:ppo-s1-100k@epsilon:0.1"],
                          "Breakout", 4)
    assert [e.name for e in roster] == ["embedded", "embedded-sample-T1", "embedded-sample-T0.5",
                                        "ppo-s1-100k-epsilon-0.1"]
    players = [instantiate(e.config) for e in roster]
    assert len({p.identity for p in players}) == 4, "each mode is its own player, with its own datasets"
    assert players[1].play.policy == "sample" and players[3].play.epsilon == 0.1
    for bad, named in (("random@sample", "no play mode"), ("embedded@boltzmann", "@boltzmann"),
                       ("embedded@sample:0", "player.temperature=0.0")):
        with pytest.raises(RosterError, match=named):
            parse_roster(["embedded", bad], "Breakout", 4)


@pytest.mark.slow
def test_one_network_greedy_and_sampling_are_told_apart_and_the_sampler_is_scored_against_its_own_likelihood(
        tmp_path, cache):  # noqa: F811
    from bc_lightning.identify import identify

    res = identify(_cfg(tmp_path, cache.parent, "players=[embedded,embedded@sample]", "eval.heldout.episodes=4",
                        "identify.cross_imitation=false"))
    greedy, sampler = res["players"]
    assert sampler["name"] == "embedded-sample-T1" and "own_likelihood" not in greedy
    own = sampler["own_likelihood"]
    # The player's own log-likelihood of what it drew is the most any model of it can give on average;
    # a one-epoch clone falls short, and the gap is their difference.
    assert own["player_nats_per_step"] < 0 and own["gap_nats_per_step"] > 0
    assert own["gap_nats_per_step"] == pytest.approx(own["player_nats_per_step"] - own["clone_nats_per_step"])
    assert "its clone's" in (tmp_path / "identify.md").read_text()
    assert res["accuracy"]["clone_selected"]["full"] >= 0.5
