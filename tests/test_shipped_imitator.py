"""The imitator that ships with the package: pickle-free, and the committed row's own weights."""

from __future__ import annotations

import json
import math
import zipfile

import numpy as np
import pytest

from bc_lightning.models import CombinedVAE, checkpoint_provenance, load_imitator
from bc_lightning.models.ship import fixed_noise_correct, trajectory_batches
from bc_lightning.models.shipped import resolve_imitator_path, shipped_card, shipped_imitators
from bc_lightning.recorded_paths import resolve_recorded_path
from tests.conftest import REPO

SHIPPED = "MsPacman-combined"


@pytest.fixture(scope="module")
def card() -> dict:
    return shipped_card(shipped_imitators()[SHIPPED])


def test_shipped_weights_need_no_pickle(card):
    """The .npz is plain arrays (np.load without pickle reads every member), float16, not a zip of pickles."""
    path = shipped_imitators()[SHIPPED]
    with np.load(path, allow_pickle=False) as z:
        dtypes = {z[k].dtype.kind for k in z.files}
        floats = {z[k].dtype for k in z.files if z[k].dtype.kind == "f"}
    assert floats == {np.dtype(np.float16)} and dtypes <= {"f", "i", "u", "U"}
    with zipfile.ZipFile(path) as zf:
        assert not [n for n in zf.namelist() if n.endswith(".pkl") or "data.pkl" in n]
    model = load_imitator(path, game="MsPacman", n_actions=9)
    assert isinstance(model, CombinedVAE) and not model.training
    assert next(model.parameters()).dtype.is_floating_point and str(next(model.parameters()).dtype) == "torch.float32"


def test_shipped_card_names_the_committed_row_and_its_checkpoint(card):
    """The card's result is a committed file, its checkpoint the one that row evaluated, its player the embedded one."""
    result = json.loads((REPO / card["result"]).read_text())
    assert result["game"] == card["game"] == "MsPacman" and result["model"] == card["model"] == "combined"
    assert result["checkpoints"][card["weights"]].endswith(f"epoch{card['epoch']}.ckpt")
    assert result["player"]["sha256"] == card["player"]["sha256"]
    from bc_lightning.utils import sha256_file

    assert sha256_file(resolve_recorded_path(card["player"]["file"], REPO)) == card["player"]["sha256"]
    assert checkpoint_provenance(shipped_imitators()[SHIPPED]) == {
        "weights": "best", "epoch": card["epoch"], "global_step": card["global_step"]}


def test_shipped_card_accuracy_is_the_committed_rows(card):
    """On the whole validation split, float16 storage changes no correct count, and the accuracy
    under the card's fixed noise is the committed best within 2 SE (the row drew other noise)."""
    v = card["val_fixed_noise"]
    assert v["float16"]["correct"] == v["float32"]["correct"]
    p, n = card["committed_val_acc_best"], v["float32"]["samples"]
    assert abs(v["float16"]["acc"] - p) <= 2 * math.sqrt(p * (1 - p) / n)


def test_shipped_imitator_reproduces_its_validation_sample(tmp_path, card):
    """The fixed sample (a validation trajectory of the row, regenerated here with the embedded
    player under the row's protocol) gets exactly the float32 checkpoint's correct count."""
    from bc_lightning.data.dataset_builder import ensure_dataset
    from bc_lightning.data.protocol import Protocol
    from bc_lightning.players import load_embedded
    from omegaconf import OmegaConf

    s = card["sample"]
    assert s["trajectory"] in card["val_trajectories"]
    protocol = Protocol.from_config(OmegaConf.create(card["protocol"]))
    reader, _ = ensure_dataset("MsPacman", load_embedded("MsPacman"), protocol, tmp_path, n_envs=3,
                               trajectories=s["trajectory"] + 1)
    rec = reader.records[s["trajectory"]]
    assert (rec["frames_sha256"], rec["labels_sha256"], rec["length"]) == (s["frames_sha256"], s["labels_sha256"], s["length"])
    model = load_imitator(shipped_imitators()[SHIPPED])
    assert fixed_noise_correct(model, trajectory_batches(reader, s["trajectory"]))[0] == s["correct"]["float32"] == s["correct"]["float16"]


def test_embedded_word_names_the_games_shipped_imitator(tmp_path):
    assert resolve_imitator_path("embedded", "MsPacman") == str(shipped_imitators()[SHIPPED])
    assert resolve_imitator_path("embedded:combined", "MsPacman") == str(shipped_imitators()[SHIPPED])
    assert resolve_imitator_path(str(tmp_path / "a.ckpt"), "Breakout") == str(tmp_path / "a.ckpt")
    with pytest.raises(ValueError, match=r"no imitator for Breakout.*game=MsPacman"):
        resolve_imitator_path("embedded", "Breakout")
    with pytest.raises(ValueError, match="of model cnn"):
        resolve_imitator_path("embedded:cnn", "MsPacman")


def _compose(name: str, overrides: list[str]):
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        return compose(name, overrides=overrides)


@pytest.mark.slow
def test_synthesize_runs_on_the_shipped_imitator_without_data(tmp_path, monkeypatch, card):
    """ckpt=embedded: the card's prior, no dataset looked for; the summary names the shipped file."""
    import bc_lightning.data.dataset_builder as builder
    from bc_lightning.synthesize import synthesize

    def no_data(*a, **k):
        raise AssertionError("synthesize looked for a dataset")

    monkeypatch.setattr(builder, "ensure_dataset", no_data)
    cfg = _compose("synthesize", ["game=MsPacman", "ckpt=embedded", f"paths.output_dir={tmp_path}",
                                  "samples=16", "top_k=1", "traversal_steps=2"])
    s = synthesize(cfg)
    assert s["encoded"] == card["latent_prior"]["samples"] and s["ckpt"].endswith("MsPacman-combined.npz")
    assert (tmp_path / "synthetic_left.png").is_file()


@pytest.mark.slow
def test_evaluate_runs_on_the_shipped_imitator(tmp_path, card):
    """checkpoints=[embedded]: Algorithm 1 plays the shipped clone; results name its file and weights."""
    from bc_lightning.evaluate import evaluate_checkpoints

    cfg = _compose("evaluate", ["game=MsPacman", "checkpoints=[embedded]", "experiment=quick",
                                "conditions=[extrapolatory]", f"paths.output_dir={tmp_path}", "n_envs=3", "workers=0"])
    evaluate_checkpoints(cfg)
    im = json.loads((tmp_path / "results.json").read_text())["imitators"]["combined"]
    assert im["checkpoint"] == "bc_lightning/models/embedded/MsPacman-combined.npz"
    assert (im["weights"], im["epoch"]) == ("best", card["epoch"])
