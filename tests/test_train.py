"""The training app: quick preset end to end, TensorBoard tags, results.json, resume, DDP."""

from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from bc_lightning import conf_dir
from bc_lightning.recorded_paths import read_results_json

from .conftest import TINY_TRAJ

# The data tests' tiny protocol, so every test here reuses the session's dataset.
DATA = [f"data.protocol.trajectories={TINY_TRAJ}", "data.protocol.conditions=[[0,4],[30,1],[45,1]]",
        "data.protocol.max_steps=400", "data.n_envs=6"]


def _cfg(tmp: Path, cache: Path, *overrides: str):
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        return compose("train", overrides=[
            "experiment=quick", f"paths.output_dir={tmp}", f"paths.cache_dir={cache.parent}", *DATA,
            "callbacks.progress_bar=null", *overrides])


@pytest.fixture(scope="module")
def cache(tiny_dataset):
    _, _, root = tiny_dataset
    # tiny_dataset lives in <root>; the configs read datasets from <cache_dir>/datasets.
    link = Path(root).parent / "cache_for_train" / "datasets"
    link.parent.mkdir(exist_ok=True)
    if not link.exists():
        link.symlink_to(root)
    return link


def test_quick_combined_end_to_end_with_tensorboard(tmp_path, cache):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from bc_lightning.train import train

    cfg = _cfg(tmp_path, cache, "model=combined")
    res = train(cfg)
    raw = json.loads((tmp_path / "results.json").read_text())
    # The file names no machine's folders: its checkpoints are relative to the run folder.
    assert raw["checkpoints"] == {"best": f"checkpoints/{Path(res['checkpoints']['best']).name}", "last": "checkpoints/last.ckpt"}
    saved = read_results_json(tmp_path / "results.json")
    for key in ("game", "model", "player", "dataset", "val_acc_final", "val_acc_best", "epochs_trained",
                "wall_time_s", "checkpoints", "interpolatory", "extrapolatory"):
        assert key in saved, key
    assert saved["model"] == "combined" and saved["epochs_trained"] == 1
    assert saved["dataset"]["train_trajectories"] == 14 and saved["dataset"]["val_trajectories"] == 4
    for c in ("interpolatory", "extrapolatory"):
        for k in ("mean", "se2", "episodes", "steps", "nonrepeated_mean"):
            assert k in saved[c]
        assert saved[c]["actions"] == ["NOOP", "FIRE", "RIGHT", "LEFT"], "the confusion matrix's labels"
        assert len(saved[c]["confusion"]) == 4
    assert saved["interpolatory"]["episodes"] == 6 and saved["extrapolatory"]["episodes"] == 3
    assert Path(saved["checkpoints"]["last"]).is_file() and Path(saved["checkpoints"]["best"]).is_file()
    from bc_lightning.models import checkpoint_provenance

    # Every evaluation says which weights it scored: the callback the final ones; the files say theirs.
    assert saved["interpolatory"]["weights"] == saved["extrapolatory"]["weights"] == "final"
    assert checkpoint_provenance(saved["checkpoints"]["best"])["weights"] == "best"
    assert checkpoint_provenance(saved["checkpoints"]["last"]) == {"weights": "final", "epoch": 0, "global_step": saved["global_steps"]}
    assert (tmp_path / "eval_per_episode.csv").read_text().count("\n") == 1 + 6 + 3
    assert res["val_acc_final"] == saved["val_acc_final"]
    for named in ("trajectories 18", "limit_train_batches 40", "interpolatory episodes 6", "player embedded-ppo-Breakout"):
        assert named in saved["label"], (named, saved["label"])

    # TensorBoard lists the run by its name (not "."), and its first scalar card is a metric.
    assert [p.name for p in (tmp_path / "tensorboard").iterdir()] == ["Breakout_combined_quick"]
    ea = EventAccumulator(str(tmp_path / "tensorboard" / "Breakout_combined_quick"),
                          size_guidance={"images": 0, "tensors": 0})
    ea.Reload()
    tags = ea.Tags()
    for t in ("train/loss", "train/loss_recon", "train/loss_kl", "train/loss_pred", "train/loss_l2", "train/acc",
              "val/loss_recon", "val/acc", "trainer/lr-Adam", "trainer/epoch", "eval/interpolatory/acc",
              "eval/extrapolatory/acc"):
        assert t in tags["scalars"], (t, tags["scalars"])
    assert "epoch" not in tags["scalars"] and "lr-Adam" not in tags["scalars"]
    assert sorted(tags["scalars"])[0] == "eval/extrapolatory/acc"
    assert "val/reconstructions" in tags["images"]
    assert "eval/interpolatory/confusion" in tags["images"]
    hp = ea.PluginTagToContent("hparams")
    assert "_hparams_/experiment" in hp and "_hparams_/session_start_info" in hp
    from tensorboard.plugins.hparams.plugin_data_pb2 import HParamsPluginData

    # One hparams session, with the hyperparameters that tell runs apart and nothing else.
    start = HParamsPluginData.FromString(hp["_hparams_/session_start_info"]).session_start_info
    assert set(start.hparams) == {"run/game", "run/model", "run/player", "run/lr", "setting/l2", "setting/alpha",
                                  "setting/latent_dim", "setting/epochs", "setting/train_trajectories",
                                  "run/precision", "setting/seed", "setting/tags"}
    # TensorBoard sorts them by name and shows the first five: these five.
    assert sorted(start.hparams)[:5] == ["run/game", "run/lr", "run/model", "run/player", "run/precision"]
    assert start.hparams["run/model"].string_value == "combined" and start.hparams["setting/tags"].string_value == "quick"
    assert start.hparams["setting/train_trajectories"].number_value == 14
    # Its metrics are Algorithm 1's accuracies beside val acc, with the run's values.
    exp = HParamsPluginData.FromString(hp["_hparams_/experiment"]).experiment
    names = {m.name.tag for m in exp.metric_infos}
    assert names == {"hp/val_acc", "hp/val_acc_best"} | {
        f"hp/{c}_{m}" for c in ("interpolatory", "extrapolatory")
        for m in ("acc", "acc_nonrepeated", "ceiling", "acc_over_ceiling", "kl_nats")}
    for name in names:
        assert name in tags["scalars"], name
    assert ea.Scalars("hp/interpolatory_acc")[-1].value == pytest.approx(saved["interpolatory"]["mean"])
    # A greedy player: its ceiling is 1, so accuracy / ceiling is the accuracy.
    assert ea.Scalars("hp/interpolatory_ceiling")[-1].value == 1.0
    assert ea.Scalars("hp/interpolatory_acc_over_ceiling")[-1].value == pytest.approx(saved["interpolatory"]["mean"])
    assert "eval/interpolatory/kl_nats" in tags["scalars"]
    # One evaluation is also a table in the Text tab, not a single dot.
    assert "eval/algorithm1/text_summary" in tags["tensors"]
    assert "synthetic/frames" in tags["images"], "Combined VAE: synthetic frames at the end of training"


@pytest.mark.slow
@pytest.mark.parametrize("model", ["cnn", "separate"])
def test_quick_other_models(tmp_path, cache, model):
    from bc_lightning.train import train

    res = train(_cfg(tmp_path, cache, f"model={model}", "eval.extrapolatory.episodes=2",
                     "eval.interpolatory.episodes=2"))
    assert res["model"] == model
    assert res["epochs_trained"] == (2 if model == "separate" else 1)
    if model == "separate":
        assert (tmp_path / "checkpoints" / "stage1_vae.ckpt").is_file()


def test_pong_cnn_gets_its_own_hyperparameters():
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        pong = compose("train", overrides=["game=Pong", "model=cnn"])
        brk = compose("train", overrides=["game=Breakout", "model=cnn"])
        pong_comb = compose("train", overrides=["game=Pong", "model=combined"])
    assert (pong.model.lr, pong.model.l2) == (1e-4, 1e-8)
    assert (brk.model.lr, brk.model.l2) == (1e-3, 1e-4)
    assert (pong_comb.model.lr, pong_comb.model.l2) == (1e-3, 1e-2)


def test_quick_and_debug_runs_are_tagged_in_their_folder_names():
    from omegaconf import OmegaConf

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        runs = {name: compose("train", overrides=o, return_hydra_config=True)
                for name, o in [("full", []), ("quick", ["experiment=quick"]), ("debug", ["debug=limit"]),
                                ("fdr", ["debug=fdr"])]}
    for name, cfg in runs.items():
        pattern = OmegaConf.to_container(cfg.hydra.run, resolve=False)["dir"]
        subdir = OmegaConf.to_container(cfg.hydra.sweep, resolve=False)["subdir"]
        assert pattern.endswith("${run_tag}") and subdir.endswith("${run_tag}")
        assert cfg.run_tag == {"full": "", "quick": "_quick"}.get(name, "_debug"), name


def test_unknown_model_lists_the_three():
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        with pytest.raises(Exception) as e:
            compose("train", overrides=["model=transformer"])
    for m in ("cnn", "combined", "separate"):
        assert m in str(e.value)


def _cmd(tmp: Path, cache: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "bc_lightning.train", "experiment=quick", f"hydra.run.dir={tmp}",
            f"paths.cache_dir={cache.parent}", *DATA, "callbacks.progress_bar=null",
            "eval.interpolatory.episodes=2", "eval.extrapolatory.episodes=2", *extra]


@pytest.mark.slow
def test_killed_run_resumes_with_ckpt_path_last(tmp_path, cache):
    cmd = _cmd(tmp_path, cache, "model=cnn", "epochs=3", "trainer.limit_train_batches=8")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    last = tmp_path / "checkpoints" / "last.ckpt"
    deadline = time.time() + 240
    while time.time() < deadline and not last.exists():
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert last.exists(), "the run wrote a checkpoint before it was killed"
    assert not (tmp_path / "results.json").exists()
    subprocess.run(cmd + ["ckpt_path=last"], check=True, capture_output=True)
    res = read_results_json(tmp_path / "results.json")
    assert res["epochs_trained"] == 3 and res["global_steps"] == 3 * 8
    # last.ckpt is the end of training (not the best epoch), overwritten in place by the resumed run.
    import torch

    ckpt = torch.load(last, map_location="cpu", weights_only=True)
    assert (ckpt["epoch"], ckpt["global_step"]) == (2, 3 * 8)
    assert res["checkpoints"]["last"] == str(last)
    assert not list(last.parent.glob("last-v*.ckpt"))


@pytest.mark.slow
def test_resuming_a_finished_run_never_empties_its_results(tmp_path, cache):
    """A finished run resumed keeps its results; one killed during its final evaluation (last.ckpt
    at the final epoch, no results.json yet) is completed: final validation and Algorithm 1."""
    from bc_lightning.train import train

    first = train(_cfg(tmp_path, cache, "model=cnn", "trainer.limit_train_batches=4", "eval.interpolatory.episodes=2",
                       "eval.extrapolatory.episodes=2"))
    # The README's resume: the same command with ckpt_path=last (which refuses a run with no checkpoint).
    cfg = _cfg(tmp_path, cache, "model=cnn", "trainer.limit_train_batches=4", "eval.interpolatory.episodes=2",
               "eval.extrapolatory.episodes=2", "ckpt_path=last")
    saved = (tmp_path / "results.json").read_bytes()
    assert first["val_acc_final"] is not None and first["metrics"]
    again = train(cfg)
    assert (tmp_path / "results.json").read_bytes() == saved, "a complete result is left as it is"
    assert again["val_acc_final"] == first["val_acc_final"]

    (tmp_path / "results.json").unlink()  # the state a kill during the final evaluation leaves
    done = train(cfg)
    assert done["val_acc_final"] == first["val_acc_final"] and done["metrics"]["val/acc"] == first["val_acc_final"]
    assert done["epochs_trained"] == first["epochs_trained"] and done["global_steps"] == first["global_steps"]
    for c in ("interpolatory", "extrapolatory"):
        assert done[c]["episodes"] == 2 and done[c]["mean"] == first[c]["mean"]
    assert json.loads((tmp_path / "results.json").read_text())["val_acc_final"] == first["val_acc_final"]


@pytest.mark.slow
def test_ddp_two_cpu_ranks_train_disjoint_shards(tmp_path, cache):
    from types import SimpleNamespace

    from bc_lightning.data.datamodule import AtariDataModule
    from bc_lightning.data.store import DatasetReader
    from bc_lightning.models import load_imitator

    rec = tmp_path / "batches"
    cmd = _cmd(tmp_path, cache, "model=cnn", "trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2",
               "trainer.limit_train_batches=4", "trainer.limit_val_batches=2",
               f"+callbacks.record={{_target_:tests.helpers.RecordBatches,dirpath:{rec}}}")
    subprocess.run(cmd, check=True, capture_output=True, cwd=Path(__file__).resolve().parents[1], timeout=400)
    got = [json.loads((rec / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert got[0]["pid"] != got[1]["pid"], "two processes"
    reader = DatasetReader(read_results_json(tmp_path / "results.json")["dataset"]["dir"], verify="none")
    dm = AtariDataModule(reader, base_trajectories=TINY_TRAJ)
    for r in (0, 1):
        dm.trainer = SimpleNamespace(world_size=2, global_rank=r)
        loader = dm.train_dataloader()
        loader.sampler.set_epoch(0)
        want = [hashlib.sha1(obs.numpy().tobytes()).hexdigest() for obs, _ in list(loader)[:4]]
        assert got[r]["hashes"] == want, f"rank {r} trained on its own DistributedSampler shard"
    assert not set(got[0]["hashes"]) & set(got[1]["hashes"])
    model = load_imitator(tmp_path / "checkpoints" / "last.ckpt", game="Breakout", n_actions=4)
    assert model.hparams.model_name == "cnn"


@pytest.mark.parametrize("model", ["combined", "cnn", "separate"])
def test_debug_fdr_skips_algorithm1_and_the_logger(tmp_path, cache, model, one_torch_thread):
    from bc_lightning.train import train

    res = train(_cfg(tmp_path, cache, f"model={model}", "debug=fdr"))
    assert res["model"] == model and res["val_acc_final"] is not None
    assert "interpolatory" not in res and "extrapolatory" not in res, "no 600-episode evaluation"
    assert not (tmp_path / "tensorboard").exists() and not (tmp_path / "eval_per_episode.csv").exists()
    assert "debug=fdr" in res["label"] and "fast_dev_run" in res["label"]


@pytest.mark.parametrize("model", ["combined", pytest.param("separate", marks=pytest.mark.slow)])
def test_soft_targets_run_through_the_trainer_and_are_labelled(tmp_path, cache, model, one_torch_thread):
    from bc_lightning.train import train

    # The greedy session dataset: its recorded distribution is one-hot, the loader's third element.
    res = train(_cfg(tmp_path, cache, f"model={model}", "debug=fdr", "data.targets=distribution"))
    assert res["val_acc_final"] is not None and "data.targets=distribution" in res["label"]


@pytest.mark.slow
def test_debug_limit_is_obeyed_by_the_separate_vae(tmp_path, cache, one_torch_thread):
    from bc_lightning.train import train

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=[
            f"paths.output_dir={tmp_path}", f"paths.cache_dir={cache.parent}", *DATA, "model=separate", "debug=limit",
            "callbacks.progress_bar=null", "eval.interpolatory.episodes=2", "eval.extrapolatory.episodes=2",
            "callbacks.algorithm1.n_envs=2", "callbacks.algorithm1.workers=0"])
    res = train(cfg)
    # debug=limit: 1 + 1 stages of 10 batches, not the paper's 20 + 20 epochs.
    assert res["epochs_trained"] == 2 and res["global_steps"] == 2 * 10
    assert (tmp_path / "checkpoints" / "stage1_vae.ckpt").is_file()
    assert "debug=limit" in res["label"] and "limit_train_batches 10" in res["label"]


@pytest.mark.slow
def test_readme_quick_tour_scores_are_a_real_quick_runs(tmp_path):
    """The README's quick-tour figures come from `python -m bc_lightning.train experiment=quick`
    itself (its own 18-trajectory dataset, in a fresh cache): same config, same scores."""
    import re

    from bc_lightning.train import train

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    said = re.search(r"scores about\s+53%\s+\((\d+\.\d) and (\d+\.\d)%", readme)
    assert said, "the README's quick tour no longer states its two scores"
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=["experiment=quick", f"paths.output_dir={tmp_path}",
                                          f"paths.cache_dir={tmp_path / 'cache'}", "callbacks.progress_bar=null"])
    res = train(cfg)
    got = (f"{100 * res['interpolatory']['mean']:.1f}", f"{100 * res['extrapolatory']['mean']:.1f}")
    assert got == said.groups(), f"a quick run scores {got}; the README says {said.groups()}"
