"""The experiments layer: a 2-point sweep, Table III with missing players, synthesize, notebooks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from bc_lightning import conf_dir

from .test_train import DATA, _cfg, cache  # noqa: F401 - the shared fixture

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory, cache):  # noqa: F811
    from bc_lightning.train import train

    out = tmp_path_factory.mktemp("quick_combined")
    res = train(_cfg(out, cache, "model=combined", "eval.interpolatory.episodes=2", "eval.extrapolatory.episodes=2"))
    return out, res


def test_action_groups_for_every_game():
    from bc_lightning.games import GAMES, action_labels
    from bc_lightning.synthesize import action_groups

    enduro = action_groups(action_labels("Enduro"))
    assert [action_labels("Enduro")[i] for i in enduro["left"]] == ["LEFT", "DOWNLEFT", "LEFTFIRE"]
    assert [action_labels("Enduro")[i] for i in enduro["right"]] == ["RIGHT", "DOWNRIGHT", "RIGHTFIRE"]
    for g in GAMES:
        groups = action_groups(action_labels(g))
        assert groups and all(groups.values()), g


@pytest.mark.slow
def test_synthesize_writes_grids_traversals_and_tensorboard(quick_run, cache, tmp_path):  # noqa: F811
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from bc_lightning.synthesize import synthesize

    run, res = quick_run
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("synthesize", overrides=[f"ckpt={res['checkpoints']['last']}", f"paths.output_dir={tmp_path}",
                                               f"paths.cache_dir={cache.parent}", *DATA, "samples=64", "top_k=3"])
    s = synthesize(cfg)
    assert s["encoded"] == res["dataset"]["train_samples"]
    for g in ("left", "right", "fire", "noop"):
        assert (tmp_path / f"synthetic_{g}.png").is_file()
    assert len(list((tmp_path / "traversal").glob("latent_*.png"))) == 32
    ea = EventAccumulator(str(tmp_path / "tensorboard" / "Breakout_synthesize"), size_guidance={"images": 0})
    ea.Reload()
    assert "synthetic/left" in ea.Tags()["images"] and "traversal/latent_00" in ea.Tags()["images"]


def test_synthesize_refuses_a_cnn_checkpoint(tmp_path):
    import lightning as L

    from bc_lightning.models import CNNImitator
    from bc_lightning.synthesize import synthesize

    trainer = L.Trainer(max_steps=0, logger=False, enable_checkpointing=False, enable_progress_bar=False)
    trainer.strategy.connect(CNNImitator(n_actions=4, game="Breakout"))
    trainer.save_checkpoint(tmp_path / "cnn.ckpt")
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("synthesize", overrides=[f"ckpt={tmp_path / 'cnn.ckpt'}", f"paths.output_dir={tmp_path}"])
    with pytest.raises(ValueError, match="need a VAE model"):
        synthesize(cfg)


class _PaperPlayer:
    """Stands for the paper's own player (an SB2 zoo v1.4 DQN), which no loader here provides."""

    name = "sb2-zoo-dqn"
    paper_player = True


def test_protocol_deviations_are_empty_only_for_the_paper_protocol():
    from bc_lightning.paper import protocol_deviations

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        paper = compose("train", overrides=["game=Pong", "model=separate"])
        reduced = compose("train", overrides=["game=Pong", "data.protocol.trajectories=30", "epochs=10",
                                              "data.protocol.max_steps=5000", "eval.extrapolatory.episodes=60",
                                              "eval.interpolatory.sticky_p=0.0", "eval.extrapolatory.conditions=[[30,1]]"])
    assert protocol_deviations(paper, player=_PaperPlayer()) == []
    # Every player this project can load is not the paper's: the label says so.
    assert protocol_deviations(paper) == ["player embedded (paper: SB2 zoo v1.4 DQN)"]
    assert protocol_deviations(reduced, player=_PaperPlayer()) == [
        "trajectories 30 (paper 300)", "capped at 5000 steps per trajectory", "epochs 10 (paper 20)",
        "interpolatory sticky p 0.0 (paper 0.25)", "extrapolatory episodes 60 (paper 300)",
        "extrapolatory start mix [[30, 1]] (paper [[150, 1]])"]
    assert protocol_deviations(reduced, evaluation=False, player=_PaperPlayer())[-1] == "epochs 10 (paper 20)"


#: One knob per case: (overrides, text the label must contain).
KNOBS = [
    (["trainer.max_epochs=5"], "trainer.max_epochs 5"),
    (["+trainer.limit_train_batches=10"], "limit_train_batches 10"),
    (["+trainer.limit_val_batches=0.5"], "limit_val_batches 0.5"),
    (["debug=fdr"], "debug=fdr"),
    (["debug=limit"], "debug=limit"),
    (["data.batch_size=64"], "batch size 64"),
    (["model.lr=0.01"], "learning rate 0.01"),
    (["model.l2=0.1"], "λ 0.1"),
    (["model.alpha=10"], "α 10"),
    (["model.latent_dim=16"], "latent size 16"),
    (["model=separate", "model.vae_lr=0.001"], "VAE learning rate 0.001"),
    (["model=separate", "model.pred_l2=0.1"], "predictor L2 weight λ 0.1"),
    (["model=separate", "model.latent_dim=8"], "latent size 8"),
    (["game=Pong", "model=cnn", "model.lr=0.001"], "learning rate 0.001 (paper 0.0001)"),
    (["trainer.precision=bf16-mixed"], "precision bf16-mixed (paper fp32)"),
    (["epochs=10"], "epochs 10"),
    (["data.protocol.trajectories=30"], "trajectories 30"),
    (["data.protocol.conditions=[[0,1]]"], "start mix [[0, 1]]"),
    (["data.protocol.max_steps=1000"], "capped at 1000 steps per trajectory"),
    (["data.protocol.sticky_p=0.5"], "sticky p 0.5"),
    (["data.protocol.terminal_on_life_loss=false"], "terminal on life loss False"),
    (["data.split.val_fraction=0.3"], "validation fraction 0.3"),
    (["data.train_trajectories=60"], "60 training trajectories"),
    (["eval.interpolatory.episodes=30"], "interpolatory episodes 30"),
    (["eval.extrapolatory.conditions=[[100,1]]"], "extrapolatory start mix [[100, 1]]"),
    (["eval.interpolatory.sticky_p=0.0"], "interpolatory sticky p 0.0"),
    (["eval.extrapolatory.terminal_on_life_loss=false"], "extrapolatory terminal on life loss False"),
    (["eval.extrapolatory.max_steps=500"], "extrapolatory capped at 500 steps per episode"),
    (["player=hub"], "player SB3 zoo DQN (paper: SB2 zoo v1.4 DQN)"),
    (["player=file", "player.path=/agents/ppo_breakout.zip"], "player ppo_breakout.zip (paper: SB2 zoo v1.4 DQN)"),
    (["player=embedded"], "player embedded (paper: SB2 zoo v1.4 DQN)"),
]


@pytest.mark.parametrize(("overrides", "named"), KNOBS, ids=[" ".join(o) for o, _ in KNOBS])
def test_label_names_every_knob(overrides, named):
    from bc_lightning.paper import protocol_deviations

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=overrides)
    paper_player = None if overrides[0].startswith("player=") else _PaperPlayer()
    label = "; ".join(protocol_deviations(cfg, player=paper_player))
    assert label and named in label, label


def test_label_names_a_player_shipped_below_its_skill_test():
    """An embedded player shipped with --keep-failing (here the ladder's random-level 50k rung) says
    so in the label and in the player record of every result made with it; one that passes does not."""
    from bc_lightning.paper import protocol_deviations
    from bc_lightning.players import load_embedded

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=["player=embedded", "player.variant=ppo-s1-50k"])
    rung, default = load_embedded("Breakout", "ppo-s1-50k"), load_embedded("Breakout")
    assert rung.fails_skill_test == "mean - 2 SE -0.5 <= random mean + 2 SE 3.0"
    assert rung.record()["fails_skill_test"] == rung.fails_skill_test
    assert protocol_deviations(cfg, player=rung)[-1] == (
        "player embedded-Breakout-ppo-s1-50k, shipped below its skill test: mean - 2 SE -0.5 <= random "
        "mean + 2 SE 3.0 (paper: SB2 zoo v1.4 DQN)")
    assert default.fails_skill_test is None and "fails_skill_test" not in default.record()
    assert "below its skill test" not in "; ".join(protocol_deviations(cfg, player=default))


def test_generate_summary_names_a_player_shipped_below_its_skill_test():
    from bc_lightning.generate import format_summary

    info = {"dataset_dir": "/d", "player": "embedded-ppo-BeamRider", "disk_bytes": 1e6, "wall_time_s": 1.0,
            "summary": {"conditions": {0: {"trajectories": 4, "steps": 40, "mean_length": 10.0}}, "trajectories": 4,
                        "steps": 40, "truncated": 0, "mean_return_raw": 1.0, "repeated_share": 0.25}}
    assert "skill test" not in format_summary(info)
    info["player_fails_skill_test"] = "mean 680.8 < floor 700"
    assert "  the player was shipped below its skill test: mean 680.8 < floor 700" in format_summary(info).splitlines()


def test_cpu_budget_sizes_each_game_and_its_label_names_every_cut():
    """budget=cpu (and experiment=table3_cpu) take each game's sizes from conf/game_budget; Breakout
    keeps the paper's sizes; generate and evaluate read the same sizes; the label names each cut."""
    from bc_lightning.paper import protocol_deviations

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        enduro = compose("train", overrides=["game=Enduro", "model=cnn", "budget=cpu"])
        breakout = compose("train", overrides=["experiment=table3_cpu", "game=Breakout"])
        pong = compose("train", overrides=["experiment=table3_cpu", "game=Pong", "model=cnn"])
        gen = compose("generate", overrides=["game=Enduro", "budget=cpu"])
        ev = compose("evaluate", overrides=["game=Enduro", "budget=cpu"])
        paper = compose("train", overrides=["game=Enduro"])
    assert (enduro.data.protocol.trajectories, enduro.epochs, enduro.eval.interpolatory.episodes) == (18, 6, 18)
    assert gen.data.protocol.trajectories == ev.data.protocol.trajectories == 18
    assert ev.eval.interpolatory.episodes == ev.eval.extrapolatory.episodes == 18
    # fp32, the paper's: bf16 autocast is slower than fp32 on a CPU without bf16 units (an opt-in).
    assert enduro.torch_threads == 1 and enduro.trainer.precision == "32-true"
    assert enduro.data.protocol.conditions == paper.data.protocol.conditions and enduro.data.split == paper.data.split
    assert (breakout.data.protocol.trajectories, breakout.epochs, breakout.eval.extrapolatory.episodes) == (300, 20, 300)
    assert pong.model.lr == 1e-4, "Pong's CNN keeps its Table II override"
    assert protocol_deviations(enduro)[:4] == [
        "trajectories 18 (paper 300)", "epochs 6 (paper 20)",
        "interpolatory episodes 18 (paper 300)", "extrapolatory episodes 18 (paper 300)"]
    assert not any(d.startswith(("trajectories", "epochs", "precision", "interpolatory", "extrapolatory"))
                   for d in protocol_deviations(breakout)), "Breakout keeps the paper's full protocol"
    from bc_lightning.games import GAMES

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        for game in GAMES:
            c = compose("train", overrides=[f"game={game}", "budget=cpu"])
            assert c.data.protocol.trajectories % 6 == 0 and c.eval.interpolatory.episodes % 6 == 0, game
            assert c.data.protocol.trajectories >= 18 and c.epochs >= 1, game


def test_evaluate_label_names_a_condition_left_out():
    from bc_lightning.paper import protocol_deviations

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("evaluate", overrides=["conditions=[extrapolatory]"])
    label = protocol_deviations(cfg, training=False, player=_PaperPlayer(),
                                conditions={c: cfg.eval[c] for c in cfg.conditions})
    assert label == ["interpolatory not evaluated"]


def test_table3_skips_and_lists_games_without_a_player(tmp_path, cache, monkeypatch):  # noqa: F811
    from bc_lightning.players import sources
    from bc_lightning.report import write_report
    from bc_lightning.train import train

    # A game without a player, whichever games have one by now: an empty folder of embedded players.
    (tmp_path / "no_players").mkdir()
    monkeypatch.setattr(sources, "EMBEDDED_DIR", tmp_path / "no_players")
    res = train(_cfg(tmp_path / "qbert", cache, "game=Qbert", "model=cnn", "skip_missing_player=true"))
    assert res["status"] == "skipped: no player" and "No embedded player for Qbert" in res["reason"]
    # Without the switch the missing player is an error, never a silent substitute.
    with pytest.raises(Exception, match="No embedded player for Qbert"):
        train(_cfg(tmp_path / "qbert2", cache, "game=Qbert", "model=cnn"))
    md, _ = write_report(tmp_path)
    assert "Not run, no player available (nothing was substituted): Qbert" in md.read_text()


@pytest.mark.slow
def test_a_diverging_point_is_recorded_and_a_rerun_skips_finished_points(tmp_path):
    """A real 2-point multirun of the Combined VAE grid where lr=10 diverges at once: that point is
    recorded as failed with its reason (naming no checkpoint that does not exist), the other runs,
    sweep_summary.md is written with the winner beside Table II; the same command again runs
    nothing, and the same folder with another grid is refused in one line."""
    from stable_baselines3 import PPO

    from bc_lightning.envs import make_sb3_vec_env

    venv = make_sb3_vec_env("MsPacman", 1, 0)
    PPO("CnnPolicy", venv, device="cpu", seed=0).save(tmp_path / "mspacman.zip")
    venv.close()
    sweep = tmp_path / "sweep"

    def run(lrs: str):
        cmd = [sys.executable, "-m", "bc_lightning.train", "hparams_search=mspacman_combined", "experiment=quick",
               "player=file", f"player.path={tmp_path / 'mspacman.zip'}", f"paths.cache_dir={tmp_path / 'cache'}",
               "data.protocol.max_steps=150", f"model.lr={lrs}", "model.l2=1e-4", "callbacks.algorithm1=null",
               "callbacks.synthetic_frames=null", "callbacks.progress_bar=null", "trainer.limit_train_batches=5",
               "torch_threads=1", f"hydra.sweep.dir={sweep}"]
        return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=600)

    first = run("1e-3,10")
    assert first.returncode == 0, first.stderr[-2000:]
    res = {p.parent.name: json.loads(p.read_text()) for p in sweep.glob("*/results.json")}
    assert len(res) == 2
    bad = next(r for r in res.values() if r.get("status") == "failed")
    assert "non-finite loss" in bad["reason"] and "No checkpoint was written before it" in bad["reason"]
    assert "last good checkpoint" not in bad["reason"]
    text = (sweep / "sweep_summary.md").read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and "model.lr=" in ln]
    assert len(rows) == 2 and sum("failed: non-finite loss" in r for r in rows) == 1
    assert "(winner)" in next(r for r in rows if "model.lr=0.001" in r)
    assert "2 points (1 failed)" in text and "the paper's Table II: `model.lr=0.001" in text

    mtimes = {p: p.stat().st_mtime_ns for p in sweep.glob("*/results.json")}
    again = run("1e-3,10")
    assert again.returncode == 0 and again.stdout.count("sweep point already") + again.stderr.count(
        "sweep point already") == 2
    assert {p: p.stat().st_mtime_ns for p in sweep.glob("*/results.json")} == mtimes

    other = run("1e-2,10")
    assert other.returncode == 2
    lines = [ln for ln in other.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "holds another sweep point (model.lr=0.001, not model.lr=0.01)" in lines[0]
    assert "Traceback" not in other.stderr
    # The refused re-run rewrote Hydra's own overrides.yaml; the summary still names what ran.
    assert "model.lr=0.001" in (sweep / "sweep_summary.md").read_text()


@pytest.mark.parametrize("nb", ["01_dataset.ipynb", "02_latent_space.ipynb", "03_results.ipynb"])
@pytest.mark.slow
def test_notebook_executes(nb, quick_run, cache, monkeypatch):  # noqa: F811
    import nbformat
    from nbclient import NotebookClient

    run, res = quick_run
    monkeypatch.setenv("BC_DATASET", res["dataset"]["dir"])
    monkeypatch.setenv("BC_CKPT", res["checkpoints"]["last"])
    monkeypatch.setenv("BC_RESULTS", str(run))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    book = nbformat.read(REPO / "notebooks" / nb, as_version=4)
    assert all(not c.get("outputs") for c in book.cells if c.cell_type == "code"), "stored without outputs"
    NotebookClient(book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(REPO)}}).execute()


@pytest.mark.slow
def test_latent_notebook_runs_on_the_shipped_imitator_without_any_setting(monkeypatch):
    """Nothing set: 02 uses the shipped MsPacman Combined VAE and its card's prior, no dataset."""
    import nbformat
    from nbclient import NotebookClient

    for v in ("BC_DATASET", "BC_CKPT"):
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    book = nbformat.read(REPO / "notebooks" / "02_latent_space.ipynb", as_version=4)
    NotebookClient(book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(REPO)}}).execute()
    first = "".join(o.get("text", "") for o in book.cells[1].outputs)
    assert "MsPacman-combined.npz" in first and "its card's (8248 training samples)" in first


@pytest.mark.slow
def test_synthesize_fits_the_prior_on_the_checkpoints_own_training_data(quick_run, cache, tmp_path, monkeypatch):  # noqa: F811
    """No data overrides: the data and cache come from the run folder the checkpoint sits in."""
    from omegaconf import OmegaConf

    import bc_lightning.data.dataset_builder as gen
    from bc_lightning.synthesize import synthesize

    run, res = quick_run
    (run / ".hydra").mkdir(exist_ok=True)
    OmegaConf.save(_cfg(run, cache, "model=combined"), run / ".hydra" / "config.yaml")  # as Hydra writes it
    real = gen.ensure_dataset

    def only_the_runs_data(game, player, protocol, cache_root, **kw):
        assert Path(cache_root) == cache, f"looked for data in {cache_root}, not the run's {cache}"
        assert protocol.trajectories == 18, "the run's protocol, not the paper's 300 trajectories"
        return real(game, player, protocol, cache_root, **kw)

    monkeypatch.setattr(gen, "ensure_dataset", only_the_runs_data)
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("synthesize", overrides=[f"ckpt={res['checkpoints']['last']}", f"paths.output_dir={tmp_path}",
                                               "samples=16", "top_k=1", "traversal_steps=2"])
    s = synthesize(cfg)
    assert s["encoded"] == res["dataset"]["train_samples"]


@pytest.mark.parametrize(("nb", "says"), [("01_dataset.ipynb", "No dataset under"), ("02_latent_space.ipynb", "Set BC_DATASET")])
@pytest.mark.slow
def test_a_notebook_says_what_it_is_missing_in_its_first_code_cell(nb, says, tmp_path, monkeypatch):
    """01 without a dataset; 02 with a checkpoint of the user's but not its dataset."""
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    for v in ("BC_DATASET", "BC_CKPT"):
        monkeypatch.delenv(v, raising=False)
    if nb == "02_latent_space.ipynb":
        monkeypatch.setenv("BC_CKPT", str(tmp_path / "mine.ckpt"))
    monkeypatch.setenv("BC_CACHE", str(tmp_path / "empty-cache"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    book = nbformat.read(REPO / "notebooks" / nb, as_version=4)
    with pytest.raises(CellExecutionError, match=says):
        NotebookClient(book, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(REPO)}}).execute()
    code = [c for c in book.cells if c.cell_type == "code"]
    assert code[0].outputs and all(not c.outputs for c in code[1:]), "it stops in the first code cell"


@pytest.mark.parametrize("sweep", ["mspacman_combined", "mspacman_cnn", "mspacman_separate", "mspacman_separate_predictor"])
def test_a_sweep_cpu_folder_is_fixed_and_resolves_before_hydra_starts(sweep):
    """budget=sweep_cpu's sweep folder resolves without HydraConfig: Hydra's basic sweeper reads it
    before HydraConfig is set (a ${hydra:...} interpolation there stopped every sweep at once)."""
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=[f"hparams_search={sweep}", "budget=sweep_cpu"], return_hydra_config=True)
    assert cfg.hydra.sweep.dir == f"multirun/sweep_mspacman/{sweep}"
