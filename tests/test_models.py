"""Tests of the three imitators: shapes, parameter counts, losses, training, checkpoints."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import lightning as L
import pytest
import torch
import torch.nn.functional as F
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback, ModelCheckpoint
from lightning.pytorch.loggers import TensorBoardLogger
from omegaconf import OmegaConf
from torch import nn
from torch.utils.data import DataLoader, TensorDataset

from bc_lightning import conf_dir
from bc_lightning.models import (
    MODELS,
    CNNImitator,
    CombinedVAE,
    SeparateVAE,
    StageCheckpoint,
    get_model_class,
    load_imitator,
)
from bc_lightning.models.imitator_module import ADAM_EPS, GRID_HEADER_PX, CosineToZero, make_recon_grid
from bc_lightning.models.blocks import (
    Decoder,
    Encoder,
    NatureCNN,
    Predictor,
    SameConvTranspose2d,
    SamePadConv2d,
    kernel_l2,
)
from bc_lightning.models.losses import (
    combined_loss,
    kl_divergence,
    prediction_loss,
    recon_bce,
    recon_bce_per_sample,
)

N_ACTIONS = 4  # Breakout
GAME = "Breakout"


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def n_params(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def random_loader(n: int = 12, batch_size: int = 4, seed: int = 0) -> DataLoader:
    g = torch.Generator().manual_seed(seed)
    obs = torch.randint(0, 256, (n, 4, 84, 84), dtype=torch.uint8, generator=g)
    act = torch.randint(0, N_ACTIONS, (n,), generator=g)
    return DataLoader(TensorDataset(obs, act), batch_size=batch_size)


def tiny_trainer(tmp_path: Path, max_epochs: int = 1, **kwargs) -> L.Trainer:
    opts = dict(
        accelerator="cpu",
        devices=1,
        max_epochs=max_epochs,
        limit_train_batches=2,
        limit_val_batches=1,
        num_sanity_val_steps=0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=tmp_path,
    )
    opts.update(kwargs)
    return L.Trainer(**opts)


# --------------------------------------------------------------------------- shapes and counts


def test_encoder_layer_shapes() -> None:
    enc = Encoder(32)
    x = torch.rand(2, 4, 84, 84)
    h1 = F.relu(enc.conv1(x))
    assert h1.shape == (2, 32, 42, 42)
    h2 = F.relu(enc.conv2(h1))
    assert h2.shape == (2, 64, 21, 21)
    h3 = F.relu(enc.conv3(h2))
    assert h3.shape == (2, 64, 21, 21)
    flat = enc.features(x)
    assert flat.shape == (2, 28_224)
    # the flatten is channel-first: element (c, h, w) sits at c*441 + h*21 + w
    assert torch.equal(flat[:, 5 * 441 + 3 * 21 + 7], h3[:, 5, 3, 7])
    assert enc.fc(flat).shape == (2, 32)
    mean, logvar = enc(x)
    assert mean.shape == logvar.shape == (2, 32)


def test_decoder_layer_shapes() -> None:
    dec = Decoder(32)
    z = torch.randn(3, 32)
    h = F.relu(dec.fc(z))
    assert h.shape == (3, 28_224)
    h = h.view(3, 64, 21, 21)
    h = F.relu(dec.deconv1(h))
    assert h.shape == (3, 64, 21, 21)
    h = F.relu(dec.deconv2(h))
    assert h.shape == (3, 32, 42, 42)
    assert dec.deconv3(h).shape == (3, 4, 84, 84)
    out = dec(z)
    assert out.shape == (3, 4, 84, 84)
    assert out.min() < 0 or out.max() > 1, "the decoder returns logits, not a sigmoid"


def test_cnn_layer_shapes() -> None:
    cnn = NatureCNN(6)
    x = torch.rand(2, 4, 84, 84)
    h = F.relu(cnn.conv1(x))
    assert h.shape == (2, 32, 20, 20)  # (84 - 8) / 4 + 1
    h = F.relu(cnn.conv2(h))
    assert h.shape == (2, 64, 9, 9)  # (20 - 4) / 2 + 1
    h = F.relu(cnn.conv3(h))
    assert h.shape == (2, 64, 7, 7)  # 9 - 3 + 1
    assert cnn.features(x).shape == (2, 3136)
    assert cnn.fc(cnn.features(x)).shape == (2, 512)
    assert cnn(x).shape == (2, 6)


def test_parameter_counts() -> None:
    # Encoder: three convs (k*k*in*out + out), Dense 28224->32, two heads 32->32.
    enc_counts = [
        3 * 3 * 4 * 32 + 32,  # 1,184
        3 * 3 * 32 * 64 + 64,  # 18,496
        3 * 3 * 64 * 64 + 64,  # 36,928
        28_224 * 32 + 32,  # 903,200
        32 * 32 + 32,  # 1,056 z_mean
        32 * 32 + 32,  # 1,056 z_logvar
    ]
    assert sum(enc_counts) == 961_920
    assert n_params(Encoder(32)) == 961_920
    # Decoder: Dense 32->28224, deconvs (k*k*in*out + out).
    dec_counts = [
        32 * 28_224 + 28_224,  # 931,392
        3 * 3 * 64 * 64 + 64,  # 36,928
        3 * 3 * 64 * 32 + 32,  # 18,464
        3 * 3 * 32 * 4 + 4,  # 1,156
    ]
    assert sum(dec_counts) == 987_940
    assert n_params(Decoder(32)) == 987_940
    # Predictor: 32->32->4.
    assert n_params(Predictor(32, 4, 32)) == (32 * 32 + 32) + (32 * 4 + 4) == 1_188
    # NatureCNN with 4 actions.
    cnn_counts = [
        8 * 8 * 4 * 32 + 32,  # 8,224
        4 * 4 * 32 * 64 + 64,  # 32,832
        3 * 3 * 64 * 64 + 64,  # 36,928
        3136 * 512 + 512,  # 1,606,144
        512 * 4 + 4,  # 2,052
    ]
    assert sum(cnn_counts) == 1_686_180
    assert n_params(NatureCNN(4)) == 1_686_180
    # The Lightning modules hold exactly these blocks (the metrics have no parameters).
    assert n_params(CombinedVAE(N_ACTIONS, GAME)) == 961_920 + 987_940 + 1_188
    assert n_params(SeparateVAE(N_ACTIONS, GAME)) == 961_920 + 987_940 + 1_188
    assert n_params(CNNImitator(N_ACTIONS, GAME)) == 1_686_180


# --------------------------------------------------------------------------- TF "same" padding


def test_same_conv_stride2_pads_after_only() -> None:
    # 4x4 input 0..15, 3x3 kernel of ones, stride 2: TF pads one row/col after, none before.
    conv = SamePadConv2d(1, 1, 3, stride=2)
    with torch.no_grad():
        conv.weight.fill_(1.0)
        conv.bias.zero_()
    x = torch.arange(16.0).view(1, 1, 4, 4)
    y = conv(x)[0, 0]
    assert y.shape == (2, 2)
    g = x[0, 0]
    assert y[0, 0] == g[0:3, 0:3].sum()  # window rows 0-2, cols 0-2
    assert y[0, 1] == g[0:3, 2:4].sum()  # cols 2-3 plus the zero pad
    assert y[1, 0] == g[2:4, 0:3].sum()
    assert y[1, 1] == g[2:4, 2:4].sum()
    # PyTorch's symmetric padding=1 samples a grid shifted by one pixel
    sym = F.conv2d(x, conv.weight, conv.bias, stride=2, padding=1)[0, 0]
    assert sym[0, 0] == g[0:2, 0:2].sum() != y[0, 0]


def test_same_conv_stride1_is_padding_1() -> None:
    conv = SamePadConv2d(3, 5, 3, stride=1)
    x = torch.randn(2, 3, 21, 21)
    torch.testing.assert_close(conv(x), F.conv2d(x, conv.weight, conv.bias, padding=1))


def test_same_deconv_stride2_keeps_first_2n() -> None:
    # A single 1 at (0, 0) spreads the kernel over rows/cols 0-2 of the unpadded 5x5 output;
    # TF keeps the first 4x4, so the whole kernel appears at the top-left.
    deconv = SameConvTranspose2d(1, 1, 3, stride=2)
    kernel = torch.arange(1.0, 10.0).view(3, 3)
    with torch.no_grad():
        deconv.weight.copy_(kernel.view(1, 1, 3, 3))
        deconv.bias.zero_()
    x = torch.zeros(1, 1, 2, 2)
    x[0, 0, 0, 0] = 1.0
    y = deconv(x)[0, 0]
    assert y.shape == (4, 4)
    assert torch.equal(y[0:3, 0:3], kernel)
    # padding=1, output_padding=1 keeps the window one pixel later: the kernel's first row is lost
    shifted = F.conv_transpose2d(x, deconv.weight, None, stride=2, padding=1, output_padding=1)[0, 0]
    assert torch.equal(shifted[0:2, 0:2], kernel[1:3, 1:3])
    # in general: the unpadded output cropped to its first 2n rows and columns
    d = SameConvTranspose2d(3, 2, 3, stride=2)
    x = torch.randn(2, 3, 21, 21)
    full = F.conv_transpose2d(x, d.weight, d.bias, stride=2)
    assert full.shape[-1] == 43
    torch.testing.assert_close(d(x), full[..., :42, :42])


def test_same_deconv_stride1_is_padding_1() -> None:
    d = SameConvTranspose2d(4, 3, 3, stride=1)
    x = torch.randn(2, 4, 21, 21)
    torch.testing.assert_close(d(x), F.conv_transpose2d(x, d.weight, d.bias, padding=1))


# --------------------------------------------------------------------------- init and L2


def test_keras_init() -> None:
    enc, dec = Encoder(32), Decoder(32)
    for m in [*enc.modules(), *dec.modules()]:
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)):
            assert torch.count_nonzero(m.bias) == 0
    # Glorot-uniform: U(-b, b), b = sqrt(6 / (fan_in + fan_out)); std b / sqrt(3)
    bound = math.sqrt(6 / (28_224 + 32))
    w = enc.fc.weight
    assert w.abs().max() <= bound
    assert w.std().item() == pytest.approx(bound / math.sqrt(3), rel=0.02)
    # transposed conv 64->32, 3x3: fans 64*9 and 32*9
    bound = math.sqrt(6 / (64 * 9 + 32 * 9))
    assert dec.deconv2.weight.abs().max() <= bound
    assert dec.deconv2.weight.abs().max() > 0.9 * bound


def test_kernel_l2_excludes_biases() -> None:
    net = nn.Sequential(nn.Linear(2, 3), nn.Conv2d(1, 2, 1), nn.ConvTranspose2d(2, 1, 2), nn.ReLU())
    with torch.no_grad():
        net[0].weight.fill_(2.0)  # 6 weights * 4 = 24
        net[1].weight.fill_(1.0)  # 2 weights * 1 = 2
        net[2].weight.fill_(3.0)  # 2*1*2*2 = 8 weights * 9 = 72
        for m in net[:3]:
            m.bias.fill_(100.0)  # must not count
    assert kernel_l2(net).item() == pytest.approx(24 + 2 + 72)
    assert kernel_l2(net[0], net[2]).item() == pytest.approx(24 + 72)
    assert kernel_l2(nn.ReLU()).item() == 0.0


# --------------------------------------------------------------------------- losses


def _bce(t: float, logit: float) -> float:
    p = 1 / (1 + math.exp(-logit))
    return -(t * math.log(p) + (1 - t) * math.log(1 - p))


def test_recon_bce_hand_computed() -> None:
    # 2 samples, 2 channels, 1x2 pixels: mean over channels, sum over pixels, mean over batch
    logits = torch.tensor([[[[0.0, 1.0]], [[2.0, -1.0]]], [[[-2.0, 0.5]], [[0.0, 0.0]]]])
    target = torch.tensor([[[[1.0, 0.0]], [[0.5, 1.0]]], [[[0.0, 1.0]], [[0.25, 0.75]]]])
    s1 = (_bce(1, 0) + _bce(0.5, 2)) / 2 + (_bce(0, 1) + _bce(1, -1)) / 2
    s2 = (_bce(0, -2) + _bce(0.25, 0)) / 2 + (_bce(1, 0.5) + _bce(0.75, 0)) / 2
    torch.testing.assert_close(recon_bce_per_sample(logits, target), torch.tensor([s1, s2]))
    assert recon_bce(logits, target).item() == pytest.approx((s1 + s2) / 2, rel=1e-6)
    # zero logits: log 2 per pixel whatever the target -> 84*84*log 2 per sample
    z = torch.zeros(2, 4, 84, 84)
    assert recon_bce(z, torch.rand(2, 4, 84, 84)).item() == pytest.approx(84 * 84 * math.log(2), rel=1e-5)


def test_kl_hand_computed() -> None:
    mean = torch.tensor([[1.0, 0.0], [0.0, 2.0]])
    logvar = torch.tensor([[0.0, math.log(2.0)], [0.0, 0.0]])
    # terms 1 + lv - m^2 - e^lv: -1, log2 - 1, 0, -4 -> mean (log2 - 6) / 4 -> KL = (6 - log2) / 8
    assert kl_divergence(mean, logvar).item() == pytest.approx((6 - math.log(2)) / 8, rel=1e-6)
    assert kl_divergence(torch.zeros(3, 32), torch.zeros(3, 32)).item() == 0.0


def test_prediction_loss_and_total_hand_computed() -> None:
    logits = torch.tensor([[0.0, 0.0], [math.log(3.0), 0.0]])
    actions = torch.tensor([0, 1])
    # sample 1: -log(1/2) = log 2; sample 2: -log(1/(3+1)) = log 4
    ce = prediction_loss(logits, actions)
    assert ce.item() == pytest.approx(1.5 * math.log(2), rel=1e-6)
    total = combined_loss(torch.tensor(10.0), torch.tensor(0.5), ce, torch.tensor(40.0), alpha=1000.0, lam=0.01)
    assert total.item() == pytest.approx(10 + 0.5 + 1000 * 1.5 * math.log(2) + 0.4, rel=1e-6)


def test_cosine_to_zero() -> None:
    f = CosineToZero(10)
    assert f(0) == 1.0
    assert f(5) == pytest.approx(0.5)
    assert f(10) == pytest.approx(0.0)
    assert f(25) == pytest.approx(0.0)  # no warm restart
    with pytest.raises(ValueError):
        CosineToZero(0)


# --------------------------------------------------------------------------- module API


def test_scale_is_uint8_only() -> None:
    obs = torch.tensor([0, 51, 255], dtype=torch.uint8)
    x = CombinedVAE.scale(obs)
    assert x.dtype == torch.float32
    torch.testing.assert_close(x, torch.tensor([0.0, 0.2, 1.0]))
    with pytest.raises(TypeError, match="uint8"):
        CombinedVAE.scale(x)


@pytest.mark.parametrize("name", ["combined", "cnn", "separate"])
def test_forward_and_predict_actions(name: str) -> None:
    model = get_model_class(name)(N_ACTIONS, GAME)
    model.train()
    obs = torch.randint(0, 256, (5, 4, 84, 84), dtype=torch.uint8)
    logits = model(obs)
    assert logits.shape == (5, N_ACTIONS) and logits.dtype == torch.float32
    actions = model.predict_actions(obs)
    assert actions.shape == (5,) and actions.dtype == torch.int64
    assert not actions.requires_grad
    assert model.training, "predict_actions restores the previous mode"
    assert model.hparams["model_name"] == name


def test_predict_from_mean_is_deterministic() -> None:
    torch.manual_seed(0)
    obs = torch.randint(0, 256, (4, 4, 84, 84), dtype=torch.uint8)
    sampled = CombinedVAE(N_ACTIONS, GAME)
    with torch.no_grad():
        sampled.encoder.z_logvar.bias.fill_(2.0)  # wide posterior, so samples differ visibly
        assert not torch.equal(sampled(obs), sampled(obs))
    mean_model = CombinedVAE(N_ACTIONS, GAME, predict_from_mean=True)
    with torch.no_grad():
        torch.testing.assert_close(mean_model(obs), mean_model(obs))


def test_bad_n_actions_and_names() -> None:
    with pytest.raises(ValueError, match="Breakout has 4 actions"):
        CombinedVAE(6, "Breakout")
    with pytest.raises(ValueError, match="combined, cnn, separate"):
        get_model_class("transformer")
    assert set(MODELS) == {"combined", "cnn", "separate"}


def test_recon_grid_shape() -> None:
    grid = make_recon_grid(torch.rand(3, 4, 84, 84), torch.rand(3, 4, 84, 84), pad=2)
    assert grid.shape == (1, GRID_HEADER_PX + 3 * 86 + 2, 8 * 86 + 2)
    assert 0 <= grid.min() and grid.max() <= 1
    head = grid[0, :GRID_HEADER_PX]
    half = 4 * 86
    # The header names both halves: dark text pixels over the inputs and over the reconstructions.
    assert (head[:, :half] < 0.5).any() and (head[:, half:] < 0.5).any()


@pytest.mark.parametrize(("name", "file"), [("combined", "combined.yaml"), ("cnn", "cnn.yaml"), ("separate", "separate.yaml")])
def test_hydra_configs_instantiate(name: str, file: str) -> None:
    # The train config's top-level ``epochs`` (20, the paper's) feeds the separate model's stages.
    cfg = OmegaConf.create(
        {"epochs": 20, "game": OmegaConf.load(conf_dir() / "game" / "Pong.yaml"),
         "model": OmegaConf.load(conf_dir() / "model" / file)}
    )
    model = instantiate(cfg.model)
    assert isinstance(model, MODELS[name])
    assert model.hparams["game"] == "Pong" and model.hparams["n_actions"] == 6
    table = {
        "combined": {"lr": 1e-3, "l2": 1e-2, "alpha": 1000.0, "latent_dim": 32},
        "cnn": {"lr": 1e-3, "l2": 1e-4},
        "separate": {"vae_lr": 1e-4, "vae_l2": 1e-6, "pred_lr": 1e-2, "pred_l2": 1e-6, "vae_epochs": 20, "predictor_epochs": 20},
    }[name]
    for key, value in table.items():
        assert model.hparams[key] == value and type(model.hparams[key]) is type(value), key


# --------------------------------------------------------------------------- training with Lightning


class _GridSpy(TensorBoardLogger):
    """TensorBoardLogger that records add_image calls."""

    images: list

    @property
    def experiment(self):
        exp = super().experiment
        if not hasattr(self, "images"):
            self.images = []
            real = exp.add_image

            def add_image(tag, img, step=None, **kw):
                self.images.append((tag, tuple(img.shape), step))
                return real(tag, img, step, **kw)

            exp.add_image = add_image
        return exp


def test_combined_trains_logs_and_decays_lr(tmp_path: Path) -> None:
    model = CombinedVAE(N_ACTIONS, GAME)
    logger = _GridSpy(tmp_path, name="tb")
    trainer = tiny_trainer(tmp_path, max_epochs=2, logger=logger)
    trainer.fit(model, random_loader(), random_loader(8, seed=1))
    keys = set(trainer.callback_metrics)
    for part in ("loss", "loss_recon", "loss_kl", "loss_pred", "loss_l2", "acc"):
        assert f"train/{part}" in keys and f"val/{part}" in keys, part
    opt = trainer.optimizers[0]
    assert opt.defaults["eps"] == ADAM_EPS and opt.defaults["betas"] == (0.9, 0.999)
    assert opt.defaults["weight_decay"] == 0
    assert trainer.lr_scheduler_configs[0].interval == "step"
    assert opt.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)  # 4 steps, decayed to 0
    assert [t for t, _, _ in logger.images] == ["val/reconstructions"] * 2
    from bc_lightning.models.imitator_module import GRID_HEADER_PX

    # the 4 samples of the first val batch, under the header naming input and reconstruction
    assert logger.images[0][1] == (1, GRID_HEADER_PX + 4 * 86 + 2, 8 * 86 + 2)


def test_cnn_logs(tmp_path: Path) -> None:
    trainer = tiny_trainer(tmp_path)
    trainer.fit(CNNImitator(N_ACTIONS, GAME), random_loader(), random_loader(8, seed=1))
    keys = set(trainer.callback_metrics)
    assert {"train/loss", "train/loss_pred", "train/loss_l2", "train/acc", "val/loss", "val/loss_pred", "val/acc"} <= keys


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, Path]:
    """One checkpoint per model, saved by a real Trainer after two batches."""
    root = tmp_path_factory.mktemp("ckpts")
    out = {}
    for name, cls in MODELS.items():
        kwargs = {"vae_epochs": 1, "predictor_epochs": 1} if name == "separate" else {}
        model = cls(N_ACTIONS, GAME, **kwargs)
        trainer = tiny_trainer(root, max_epochs=2 if name == "separate" else 1, limit_train_batches=1)
        trainer.fit(model, random_loader(8), random_loader(4, seed=1))
        path = root / f"{name}.ckpt"
        trainer.save_checkpoint(path)
        sums = {k: float(v.double().sum()) for k, v in model.state_dict().items()}
        (root / f"{name}.json").write_text(json.dumps(sums))
        out[name] = path
    return out


@pytest.mark.slow
def test_load_from_checkpoint_in_fresh_process(checkpoints: dict[str, Path]) -> None:
    script = """
import json, sys
from pathlib import Path
import torch
torch.set_num_threads(1)
from bc_lightning.models import CNNImitator, CombinedVAE, SeparateVAE, load_imitator
for name, cls in [("combined", CombinedVAE), ("cnn", CNNImitator), ("separate", SeparateVAE)]:
    path = Path(sys.argv[1]) / f"{name}.ckpt"
    want = json.loads(path.with_suffix(".json").read_text())
    for model in (cls.load_from_checkpoint(path, map_location="cpu"), load_imitator(path, game="Breakout", n_actions=4)):
        assert type(model) is cls, type(model)
        assert model.hparams["model_name"] == name and model.hparams["game"] == "Breakout"
        got = {k: float(v.double().sum()) for k, v in model.state_dict().items()}
        assert got.keys() == want.keys()
        assert all(abs(got[k] - want[k]) <= 1e-9 * max(1.0, abs(want[k])) for k in want), name
print("OK")
"""
    root = checkpoints["cnn"].parent
    res = subprocess.run([sys.executable, "-c", script, str(root)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip().endswith("OK")


def test_load_imitator_refuses_wrong_game_or_actions(checkpoints: dict[str, Path]) -> None:
    path = checkpoints["combined"]
    with pytest.raises(ValueError) as err:
        load_imitator(path, game="Pong")
    msg = str(err.value)
    assert "combined" in msg and "Breakout" in msg and "Pong" in msg and str(path) in msg
    with pytest.raises(ValueError) as err:
        load_imitator(path, n_actions=6)
    msg = str(err.value)
    assert "4 actions" in msg and "6 actions" in msg
    assert isinstance(load_imitator(checkpoints["cnn"], game="Breakout", n_actions=4), CNNImitator)


# --------------------------------------------------------------------------- SeparateVAE stages


def _flat(module: nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().flatten().clone() for p in module.parameters()])


class _EpochSnapshots(Callback):
    """Copies of the encoder/decoder/predictor weights at each epoch's start and end."""

    def __init__(self) -> None:
        self.snaps: dict[tuple[int, str], dict[str, torch.Tensor]] = {}
        self.stages: dict[int, int] = {}

    def _take(self, trainer, module, when: str) -> None:
        self.snaps[(trainer.current_epoch, when)] = {
            part: _flat(getattr(module, part)) for part in ("encoder", "decoder", "predictor")
        }
        self.stages[trainer.current_epoch] = module.stage

    def on_train_epoch_start(self, trainer, module) -> None:
        self._take(trainer, module, "start")

    def on_train_epoch_end(self, trainer, module) -> None:
        self._take(trainer, module, "end")


@pytest.fixture(scope="module")
def separate_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("separate")
    L.seed_everything(0, verbose=False)
    model = SeparateVAE(N_ACTIONS, GAME, vae_epochs=1, predictor_epochs=1)
    snaps = _EpochSnapshots()
    ckpt = ModelCheckpoint(dirpath=root / "ckpt", filename="{epoch}", save_top_k=-1, every_n_epochs=1)
    trainer = tiny_trainer(
        root,
        max_epochs=2,
        limit_train_batches=3,
        enable_checkpointing=True,
        callbacks=[snaps, ckpt, StageCheckpoint(root / "stage")],
    )
    trainer.fit(model, random_loader(), random_loader(8, seed=1))
    return root, trainer, model, snaps


def test_separate_stages(separate_run) -> None:
    root, trainer, model, snaps = separate_run
    assert snaps.stages == {0: 1, 1: 2}
    s = snaps.snaps
    # stage 1: the VAE learns, the predictor is untouched
    assert not torch.equal(s[(0, "start")]["encoder"], s[(0, "end")]["encoder"])
    assert not torch.equal(s[(0, "start")]["decoder"], s[(0, "end")]["decoder"])
    assert torch.equal(s[(0, "start")]["predictor"], s[(0, "end")]["predictor"])
    # stage 2: the encoder (and decoder) are frozen, the predictor learns
    assert torch.equal(s[(1, "start")]["encoder"], s[(1, "end")]["encoder"])
    assert torch.equal(s[(1, "start")]["decoder"], s[(1, "end")]["decoder"])
    assert not torch.equal(s[(1, "start")]["predictor"], s[(1, "end")]["predictor"])
    # each schedule ran its own 3 steps down to 0
    opt_vae, opt_pred = trainer.optimizers
    assert opt_vae.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-15)
    assert opt_pred.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-15)
    scheds = [c.scheduler for c in trainer.lr_scheduler_configs]
    assert [sch.last_epoch for sch in scheds] == [3, 3]
    assert trainer.global_step == 6
    assert trainer.callback_metrics["train/stage"].item() == 2.0
    assert (root / "stage" / "stage1_vae.ckpt").is_file()
    assert {p.name for p in (root / "ckpt").iterdir()} == {"epoch=0.ckpt", "epoch=1.ckpt"}


class _ResumeProbe(Callback):
    def on_train_start(self, trainer, module) -> None:
        opt_vae, opt_pred = trainer.optimizers
        self.start = {
            "epoch": trainer.current_epoch,
            "stage": module.stage,
            "last_epochs": [c.scheduler.last_epoch for c in trainer.lr_scheduler_configs],
            "vae_adam_steps": {float(st["step"]) for st in opt_vae.state.values()},
            "pred_adam_state": len(opt_pred.state),
            "encoder": _flat(module.encoder),
            "predictor": _flat(module.predictor),
        }

    def on_train_end(self, trainer, module) -> None:
        self.end = {"encoder": _flat(module.encoder), "predictor": _flat(module.predictor)}


@pytest.mark.parametrize("ckpt_file", ["ckpt/epoch=0.ckpt", "stage/stage1_vae.ckpt"])
def test_separate_resumes_in_stage_2(separate_run, tmp_path: Path, ckpt_file: str) -> None:
    root, _, _, snaps = separate_run
    probe = _ResumeProbe()
    model = SeparateVAE(N_ACTIONS, GAME, vae_epochs=1, predictor_epochs=1)
    trainer = tiny_trainer(tmp_path, max_epochs=2, limit_train_batches=3, callbacks=[probe])
    trainer.fit(model, random_loader(), random_loader(8, seed=1), ckpt_path=root / ckpt_file)
    st = probe.start
    assert st["epoch"] == 1 and st["stage"] == 2
    # optimiser and scheduler states came back: 3 VAE steps taken, none for the predictor
    assert st["last_epochs"] == [3, 0]
    assert st["vae_adam_steps"] == {3.0}
    assert st["pred_adam_state"] == 0
    # the weights are those stage 1 ended with
    assert torch.equal(st["encoder"], snaps.snaps[(0, "end")]["encoder"])
    assert torch.equal(probe.end["encoder"], st["encoder"])
    assert not torch.equal(probe.end["predictor"], st["predictor"])
    assert [c.scheduler.last_epoch for c in trainer.lr_scheduler_configs] == [3, 3]


def test_separate_requires_matching_max_epochs(tmp_path: Path) -> None:
    model = SeparateVAE(N_ACTIONS, GAME, vae_epochs=1, predictor_epochs=1)
    trainer = tiny_trainer(tmp_path, max_epochs=3, limit_train_batches=1)
    with pytest.raises(ValueError, match="max_epochs must be 2, but it is 3"):
        trainer.fit(model, random_loader(4))


def test_stage_checkpoint_ignores_other_models(tmp_path: Path) -> None:
    trainer = tiny_trainer(tmp_path, limit_train_batches=1, callbacks=[StageCheckpoint(tmp_path / "stage")])
    trainer.fit(CNNImitator(N_ACTIONS, GAME), random_loader(4))
    assert not (tmp_path / "stage").exists()
