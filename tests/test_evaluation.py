"""Algorithm 1 sanity checks on real Breakout episodes, the evaluate command and the report."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch

from bc_lightning.env_rules import EnvRules
from bc_lightning.data.protocol import Protocol
from bc_lightning.evaluation.algorithm1 import (
    Condition,
    PlayerAsImitator,
    SeedOverlapError,
    check_seeds,
    evaluate,
)

COND = Condition(name="interpolatory", episodes=8, conditions=((0, 2), (20, 1)), seed=777, rules=EnvRules(max_steps=300))


class UniformImitator:
    n_actions = 4

    def __init__(self, seed: int) -> None:
        self.g = torch.Generator().manual_seed(seed)

    def predict_actions(self, obs):
        return torch.randint(0, 4, (len(obs),), generator=self.g)


def test_player_imitating_itself_scores_exactly_100(breakout_player):
    res = evaluate(breakout_player, {"self": PlayerAsImitator(breakout_player), "rand": UniformImitator(0)},
                   "Breakout", COND, n_envs=4)
    assert res["self"]["mean"] == 1.0 and res["self"]["se2"] == 0.0 and res["self"]["nonrepeated_mean"] == 1.0
    # Both imitators saw the very same episodes.
    assert res["self"]["steps"] == res["rand"]["steps"]
    assert [r["steps"] for r in res["self"]["per_episode"]] == [r["steps"] for r in res["rand"]["per_episode"]]
    conf = np.array(res["self"]["confusion"])
    assert conf.sum() == res["self"]["steps"] and conf.trace() == conf.sum()


@pytest.mark.slow
def test_majority_baseline_is_a_constant_imitator_scored_like_the_others(breakout_player):
    """The majority-action baseline equals Algorithm 1's score of an imitator that always predicts
    the player's most common action on those episodes; its entropy is the player's action entropy."""

    class Constant:
        n_actions = 4

        def __init__(self, a: int) -> None:
            self.a = a

        def predict_actions(self, obs):
            return torch.full((len(obs),), self.a, dtype=torch.int64)

    cond = Condition(name="interpolatory", episodes=4, conditions=((0, 1), (20, 1)), seed=778, rules=EnvRules(max_steps=150))
    first = evaluate(breakout_player, {"self": PlayerAsImitator(breakout_player)}, "Breakout", cond, n_envs=4)["self"]
    base = first["majority_baseline"]
    conf = np.array(first["confusion"])
    counts = conf.sum(1)
    assert base["action"] == int(counts.argmax())
    p = counts[counts > 0] / counts.sum()
    assert base["player_entropy_bits"] == pytest.approx(float(-(p * np.log2(p)).sum()))
    const = evaluate(breakout_player, {"c": Constant(base["action"])}, "Breakout", cond, n_envs=3)["c"]
    assert const["mean"] == pytest.approx(base["mean"]) and const["se2"] == pytest.approx(base["se2"])
    assert const["majority_baseline"] == base, "the baseline does not depend on the imitators or the envs"


def test_report_headline_counts_games_like_the_paper(tmp_path):
    """The headline under Table III: Combined within ±3 points of the CNN in both conditions, and the
    Separate VAE more than 2 SE (of the difference) behind both; the paper's own counts are 6 and 8 of 8."""
    from bc_lightning.report import headline, write_report

    def entry(mean_i, mean_e, se2=0.01):
        return {c: {"mean": m, "se2": se2, "episodes": 30, "weights": "best"}
                for c, m in (("interpolatory", mean_i), ("extrapolatory", mean_e))}

    games = {  # game -> model -> (interp, extrap)
        "Breakout": {"combined": (0.90, 0.80), "cnn": (0.91, 0.82), "separate": (0.60, 0.50)},  # both hold
        "Pong": {"combined": (0.90, 0.80), "cnn": (0.95, 0.81), "separate": (0.89, 0.70)},  # neither (5 points; sep close)
        "Qbert": {"combined": (0.70, 0.60), "cnn": (0.72, 0.58), "separate": (0.69, 0.40)},  # within; sep within 2 SE
    }
    for g, models in games.items():
        _write(tmp_path / g / "results.json", {"game": g, "player": {"name": "p"}, "imitators": {
            m: {"model": m, "checkpoint": f"/x/{g}/{m}.ckpt", "weights": "best", **entry(*v)} for m, v in models.items()}})
    from bc_lightning.report import collect

    rows, _ = collect(tmp_path)
    h = headline(rows)
    assert h["games"] == ["Breakout", "Pong", "Qbert"]
    assert h["combined_within_3"] == ["Breakout", "Qbert"] and h["separate_behind"] == ["Breakout"]
    assert len(h["paper_combined_within_3"]) == 6 and len(h["paper_separate_behind"]) == 8
    text = write_report(tmp_path)[0].read_text()
    assert "**2 of 3** games (Breakout, Qbert); paper: 6 of 8" in text and "**1 of 3** (Breakout)" in text


@pytest.mark.slow
def test_random_imitator_scores_near_chance(breakout_player):
    """A uniform imitator matches the player 1/n of the time whatever the player's action frequencies."""
    cond = Condition(name="extrapolatory", episodes=12, conditions=((0, 1),), seed=99, rules=EnvRules(max_steps=300))
    r = evaluate(breakout_player, {"rand": UniformImitator(1)}, "Breakout", cond, n_envs=6)["rand"]
    conf = np.array(r["confusion"])
    freq = conf.sum(1) / conf.sum()
    # Expected accuracy of a uniform guess against the player's action frequencies: sum_a p_a / n = 1/n.
    baseline = float((freq * 0.25).sum())
    pooled = conf.trace() / conf.sum()
    se = np.sqrt(baseline * (1 - baseline) / conf.sum())
    assert abs(pooled - baseline) < 4 * se + 1e-9, (pooled, baseline)
    assert abs(r["mean"] - 0.25) < r["se2"] * 2 + 0.05


@pytest.mark.slow
def test_same_seeds_same_per_episode_accuracies(breakout_player):
    from bc_lightning.models import CombinedVAE

    torch.manual_seed(0)
    model = CombinedVAE(n_actions=4, game="Breakout")  # predicts from a sampled z: noise must be seeded
    a = evaluate(breakout_player, {"m": model}, "Breakout", COND, n_envs=4)["m"]["per_episode"]
    b = evaluate(breakout_player, {"m": model}, "Breakout", COND, n_envs=4)["m"]["per_episode"]
    assert [r["accuracy"] for r in a] == [r["accuracy"] for r in b]


@pytest.mark.slow
def test_vae_scores_do_not_depend_on_envs_neighbours_or_global_rng(breakout_player):
    """A sampling imitator's noise comes from (episode seed, step, name): n_envs 1 or 8, alone or
    beside two others, the per-episode accuracies are identical, and torch's RNG is untouched."""
    from bc_lightning.models import CNNImitator, CombinedVAE, SeparateVAE

    torch.manual_seed(0)
    model = CombinedVAE(n_actions=4, game="Breakout")  # untrained: its actions hinge on the sampled z
    others = {"separate": SeparateVAE(n_actions=4, game="Breakout"), "cnn": CNNImitator(n_actions=4, game="Breakout")}
    cond = Condition(name="interpolatory", episodes=6, conditions=((0, 2), (20, 1)), seed=777, rules=EnvRules(max_steps=120))

    def accs(imitators, n_envs, name="combined"):
        before = torch.get_rng_state()
        res = evaluate(breakout_player, imitators, "Breakout", cond, n_envs=n_envs)
        assert torch.equal(torch.get_rng_state(), before), "evaluation leaves the global RNG alone"
        return [r["accuracy"] for r in res[name]["per_episode"]]

    alone8 = accs({"combined": model}, 8)
    assert accs({"combined": model}, 1) == alone8
    assert accs({"separate": others["separate"], "combined": model, "cnn": others["cnn"]}, 8) == alone8
    assert accs({"other": model}, 8, "other") != alone8, "the noise matters, so the checks above could fail"


def test_seed_overlap_refused_or_forced():
    data_seeds = {s.seed for s in Protocol().specs()}
    clash = Condition(name="interpolatory", episodes=5, conditions=((0, 1),), seed=0)  # the data's own seed
    with pytest.raises(SeedOverlapError, match="would replay training data"):
        check_seeds(clash, data_seeds)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        check_seeds(clash, data_seeds, force=True)
    assert w
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train")
    for name in ("interpolatory", "extrapolatory"):
        check_seeds(Condition.from_config(cfg.eval[name]), {s.seed for s in Protocol().specs(5000)})


@pytest.mark.slow
def test_an_interrupted_evaluate_keeps_each_finished_condition_and_completes_the_rest(tmp_path, monkeypatch, caplog):
    import lightning as L
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.evaluate import evaluate_checkpoints
    from bc_lightning.evaluation import algorithm1
    from bc_lightning.models import CNNImitator

    model = CNNImitator(n_actions=4, game="Breakout")
    trainer = L.Trainer(max_steps=0, logger=False, enable_checkpointing=False, enable_progress_bar=False)
    trainer.strategy.connect(model)
    ckpt = tmp_path / "cnn.ckpt"
    trainer.save_checkpoint(ckpt)

    def cfg(out):
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            return compose("evaluate", overrides=[
                f"checkpoints=[{ckpt}]", f"paths.output_dir={out}", f"paths.cache_dir={tmp_path / 'cache'}",
                "eval.interpolatory.episodes=3", "eval.extrapolatory.episodes=2", "eval.extrapolatory.max_steps=200",
                "n_envs=3"])

    whole = evaluate_checkpoints(cfg(tmp_path / "whole"))
    real, calls = algorithm1.evaluate, []

    def ctrl_c_on_the_second(*a, **kw):
        calls.append(a[3].name)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(algorithm1, "evaluate", ctrl_c_on_the_second)
    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        evaluate_checkpoints(cfg(out))
    assert (out / "conditions" / "interpolatory.json").is_file() and not (out / "results.json").exists()
    assert "kept interpolatory" in caplog.text and "python -m bc_lightning.evaluate" in caplog.text
    calls.clear()
    monkeypatch.setattr(algorithm1, "evaluate", lambda *a, **kw: calls.append(a[3].name) or real(*a, **kw))
    done = evaluate_checkpoints(cfg(out))
    assert calls == ["extrapolatory"], "only the condition left is played"
    def untimed(path):  # the same bytes but the wall times, which no two runs share
        res = json.loads(path.read_text())
        for v in res["imitators"].values():
            for c in ("interpolatory", "extrapolatory"):
                v[c].pop("wall_time_s"), v[c].pop("steps_per_s")
        return res

    assert set(done["imitators"]["cnn"]) == set(whole["imitators"]["cnn"])
    assert untimed(out / "results.json") == untimed(tmp_path / "whole" / "results.json"), (
        "the completed run equals an uninterrupted one")
    assert (out / "eval_per_episode.csv").read_text() == (tmp_path / "whole" / "eval_per_episode.csv").read_text()


@pytest.mark.slow
def test_evaluate_command_refuses_wrong_checkpoint_then_runs(tmp_path, breakout_player):
    import lightning as L
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir
    from bc_lightning.evaluate import evaluate_checkpoints, format_table
    from bc_lightning.models import CNNImitator, CombinedVAE

    paths = {}
    for name, model in {"pong": CNNImitator(n_actions=6, game="Pong"), "cnn": CNNImitator(n_actions=4, game="Breakout"),
                        "combined": CombinedVAE(n_actions=4, game="Breakout")}.items():
        trainer = L.Trainer(max_steps=0, logger=False, enable_checkpointing=False, enable_progress_bar=False)
        trainer.strategy.connect(model)
        paths[name] = tmp_path / f"{name}.ckpt"
        trainer.save_checkpoint(paths[name])

    def cfg(ckpts):
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            return compose("evaluate", overrides=[
                f"checkpoints=[{','.join(str(p) for p in ckpts)}]", f"paths.output_dir={tmp_path}",
                f"paths.cache_dir={tmp_path / 'cache'}", "eval.interpolatory.episodes=3",
                "eval.extrapolatory.episodes=2", "eval.extrapolatory.max_steps=200", "n_envs=3"])

    with pytest.raises(ValueError, match=r"Pong with 6 actions, but game Breakout and 4 actions was asked"):
        evaluate_checkpoints(cfg([paths["cnn"], paths["pong"]]))
    assert not (tmp_path / "results.json").exists(), "refused before the first episode"
    res = evaluate_checkpoints(cfg([paths["cnn"], paths["combined"]]))
    assert set(res["imitators"]) == {"cnn", "combined"}
    for v in res["imitators"].values():
        assert v["interpolatory"]["episodes"] == 3 and v["extrapolatory"]["episodes"] == 2
    assert (tmp_path / "confusion_cnn_interpolatory.png").is_file()
    assert "| cnn |" in format_table(res)

    from bc_lightning.report import write_report

    # These checkpoints were saved by hand: no ModelCheckpoint state says which weights they hold.
    assert {v["weights"] for v in res["imitators"].values()} == {"unknown"}
    with pytest.raises(FileNotFoundError, match="no best-weights results"):
        write_report(tmp_path)
    md, cs = write_report(tmp_path, weights="any")
    text = md.read_text()
    assert "| Breakout | combined | unknown |" in text and "85.8" in text and "| Breakout | cnn | unknown |" in text
    # A reduced evaluation can never pass for the paper's: the row names every departure.
    assert "| embedded-ppo-Breakout | departs [1] |" in text and "| none recorded |" not in text
    assert ("[1] Departs from the paper: interpolatory episodes 3 (paper 300); extrapolatory episodes 2 (paper 300); "
            "extrapolatory capped at 200 steps per episode; player embedded-ppo-Breakout (paper: SB2 zoo v1.4 DQN)."
            ) in text
    assert json.loads((tmp_path / "results.json").read_text())["game"] == "Breakout"


def _write(path, obj):
    """A results.json as the project's writers write it (with its format_version)."""
    from bc_lightning.results_format import write_results_json

    path.parent.mkdir(parents=True, exist_ok=True)
    write_results_json(path, obj)


def test_report_picks_best_deterministically_never_mixes_runs_and_lists_sources(tmp_path):
    import os

    from bc_lightning.report import collect, write_report

    def cond(mean, episodes, weights=None):
        return {"mean": mean, "se2": 0.01, "episodes": episodes, **({"weights": weights} if weights else {})}

    def run(name, samples, evaluated):
        ck = {"best": f"/elsewhere/{name}/checkpoints/best-epoch03.ckpt", "last": f"/elsewhere/{name}/checkpoints/last.ckpt"}
        r = {"game": "Breakout", "model": "combined", "player": {"name": "p"}, "checkpoints": ck,
             "dataset": {"train_samples": samples, "val_samples": 10, "train_trajectories": 240}, "val_acc_best": 0.9}
        if evaluated:  # the end-of-fit callback's evaluation of the final weights
            r |= {"interpolatory": cond(0.5, 300, "final"), "extrapolatory": cond(0.4, 300, "final")}
        _write(tmp_path / name / "results.json", r)
        return ck

    a, b = run("runA", 100, True), run("runB", 200, False)

    def evaluation(name, ck, means, episodes, label=None):
        _write(tmp_path / name / "results.json", {"game": "Breakout", "player": {"name": "p"}, "label": label,
               "imitators": {"combined": {"model": "combined", "checkpoint": ck, "weights": "best", "epoch": 3,
                                          "interpolatory": cond(means[0], episodes),
                                          "extrapolatory": cond(means[1], episodes)}}})

    evaluation("evalA", a["best"], (0.8, 0.7), 300)
    evaluation("evalB", b["best"], (0.6, 0.55), 12, label="interpolatory episodes 12 (paper 300)")
    outs = []
    for order in (["evalA", "evalB", "runA", "runB"], ["runB", "runA", "evalB", "evalA"]):
        for k, name in enumerate(order):  # file times must not matter
            os.utime(tmp_path / name / "results.json", (1e9 + k, 1e9 + k))
        outs.append(collect(tmp_path))
    assert outs[0] == outs[1]
    (row,), warns = outs[0]
    assert row["weights"] == "best" and row["interpolatory_mean"] == 80.0 and row["extrapolatory_mean"] == 70.0
    assert row["train_samples"] == 100, "the training counts come from the run whose checkpoint was scored"
    assert row["eval_source"] == "evalA/results.json" and row["train_source"] == "runA/results.json"
    assert any("final-weights evaluation" in w and "runA" in w for w in warns)
    assert any(w.startswith("skipped evalB/results.json") for w in warns)

    (final,), _ = collect(tmp_path, "final")
    assert (final["weights"], final["interpolatory_mean"], final["train_samples"]) == ("final", 50.0, 100)
    assert final["eval_source"] == final["train_source"] == "runA/results.json"

    text = write_report(tmp_path)[0].read_text()
    assert "| Breakout | combined | best | 80.0 ± 1.0 |" in text
    assert "- Breakout combined: evalA/results.json; runA/results.json" in text and "Left out:" in text


def test_figures_leave_the_matplotlib_backend_alone(tmp_path):
    """Library figures are bare Figures: the user's backend is never switched, PNGs still render."""
    import matplotlib

    from bc_lightning.evaluation.algorithm1 import confusion_figure
    from bc_lightning.identification.identify_outputs import accuracy_figure, matrix_figure
    from bc_lightning.synthesize import stack_grid, traversal_figure

    matplotlib.use("svg")  # whatever the user chose
    try:
        fig = confusion_figure(np.eye(4, dtype=int) * 5, ["NOOP", "FIRE", "RIGHT", "LEFT"], "t")
        fig.savefig(tmp_path / "c.png")
        frames = np.random.default_rng(0).random((2, 4, 84, 84)).astype(np.float32)
        stack_grid(frames, ["a", "b"], tmp_path / "s.png", "s")
        traversal_figure(frames, ["NOOP", "FIRE"], np.array([-1.0, 1.0]), tmp_path / "t.png", "t")
        matrix_figure(np.eye(2), ["p1", "p2"], "m", "x", "y", normalise=True).savefig(tmp_path / "m.png")
        accuracy_figure({"lengths": [1, "full"], "methods": {"clone": "clone"}, "accuracy": {"clone": {"1": 0.5, "full": 1.0}},
                         "chance": 0.5, "K": 2, "game": "Breakout", "heldout": {"trajectories": 4}}).savefig(tmp_path / "a.png")
        assert matplotlib.get_backend().lower() == "svg"
        for name in ("c.png", "s.png", "t.png", "m.png", "a.png"):
            assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        matplotlib.use("Agg")


def test_report_writes_each_label_once_and_claims_nothing_without_one():
    from bc_lightning.report import _protocol_cell

    notes: list[str] = []
    assert _protocol_cell({"label": "trajectories 18 (paper 300); epochs 6 (paper 20)"}, notes) == "departs [1]"
    assert _protocol_cell({"label": "epochs 10 (paper 20)"}, notes) == "departs [2]"
    assert _protocol_cell({"label": "trajectories 18 (paper 300); epochs 6 (paper 20)"}, notes) == "departs [1]"
    # No label is not a claim of the paper's protocol.
    assert _protocol_cell({"label": ""}, notes) == _protocol_cell({}, notes) == "none recorded"
    assert notes == ["trajectories 18 (paper 300); epochs 6 (paper 20)", "epochs 10 (paper 20)"]


def test_report_skips_a_results_file_of_another_format_version_with_one_line(tmp_path):
    """A results.json without this version's format_version is not read through guesses: it is
    skipped, and the warning names the file, what it has and what to do."""
    from bc_lightning.report import collect

    cond = {"mean": 0.8, "se2": 0.01, "episodes": 30, "weights": "best"}
    record = {"game": "Breakout", "player": {"name": "p"}, "label": "player p (paper: x)",
              "imitators": {"cnn": {"model": "cnn", "checkpoint": "/x/cnn.ckpt", "weights": "best",
                                    "interpolatory": cond, "extrapolatory": cond}}}
    _write(tmp_path / "new" / "results.json", record)
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "results.json").write_text(json.dumps(record))
    rows, warns = collect(tmp_path)
    assert len(rows) == 1 and rows[0]["eval_source"] == "new/results.json"
    old = [w for w in warns if "old/results.json" in w]
    assert len(old) == 1 and "no format_version" in old[0] and "regenerate it" in old[0]
