"""The authors' trained Breakout Combined VAE, converted, must reconstruct our Breakout frames.

The weights live in ``shared/paper/weights/`` beside the repository root (test data, not part of
the product); the tests skip when the file is absent. The reconstruction check follows
``paper/weights/README.md``: on 100 random-action Breakout stacks the authors' VAE, read through
z_mean, scores a per-sample BCE close to the data's mean-frame baseline (1,640 vs 1,632 there),
while a one-pixel padding shift scores about 5,400. That makes it a sensitive test of the
padding, the H,W,C -> C,H,W permutations and our 84x84 preprocessing geometry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from bc_lightning.models import CombinedVAE
from bc_lightning.models.keras_import import (
    PaperWeightsError,
    load_paper_weights,
    npz_key,
)
from bc_lightning.models.losses import recon_bce_per_sample

WEIGHTS = Path(__file__).resolve().parents[2] / "shared" / "paper" / "weights" / "Breakout_combined_vae.npz"
N_STACKS = 100

pytestmark = [
    pytest.mark.skipif(not WEIGHTS.is_file(), reason=f"paper weights not found at {WEIGHTS}"),
    pytest.mark.usefixtures("one_torch_thread"),
]


@pytest.fixture(scope="module")
def paper_model() -> CombinedVAE:
    model = CombinedVAE(4, "Breakout")
    load_paper_weights(WEIGHTS, model, strict=True)
    return model.eval()


@pytest.fixture(scope="module")
def breakout_stacks() -> torch.Tensor:
    """(100, 4, 84, 84) uint8 stacks from random play, a new trajectory after each life loss."""
    from bc_lightning.env_rules import EnvRules
    from bc_lightning.envs import AtariVecEnv

    env = AtariVecEnv("Breakout", 1, EnvRules(sticky_p=0.0))
    rng = np.random.default_rng(3)
    seed = 3
    env.begin(0, seed=seed, n_random=0)
    stacks = []
    try:
        while len(stacks) < N_STACKS:
            stacks.append(env.obs[0].copy())
            env.step(rng.integers(0, env.n_actions, size=1))
            if not env.active[0]:
                seed += 1
                env.begin(0, seed=seed)
    finally:
        env.close()
    return torch.from_numpy(np.stack(stacks))


def test_strict_conversion_fills_every_parameter() -> None:
    model = CombinedVAE(4, "Breakout")
    filled = load_paper_weights(WEIGHTS, model, strict=True)
    assert sorted(filled) == sorted(name for name, _ in model.named_parameters())
    with np.load(WEIGHTS) as data:
        assert len(filled) == len(data.files) == 24
        # spot checks of the layouts: conv [kh,kw,in,out] -> [out,in,kh,kw]
        k = data[npz_key("enc", 0, "kernel")]
        assert torch.equal(model.encoder.conv1.weight[5, 2, 0, 1], torch.tensor(k[0, 1, 2, 5]))
        # transposed conv [kh,kw,out,in] -> [in,out,kh,kw]
        k = data[npz_key("dec", 2, "kernel")]
        assert torch.equal(model.decoder.deconv2.weight[7, 3, 2, 0], torch.tensor(k[2, 0, 3, 7]))
        # encoder Dense input: Keras row (h,w,c) = h*21*64 + w*64 + c -> our column c*441 + h*21 + w
        k = data[npz_key("enc", 3, "kernel")]
        h, w, c = 4, 17, 50
        assert torch.equal(model.encoder.fc.weight[9, c * 441 + h * 21 + w], torch.tensor(k[h * 1344 + w * 64 + c, 9]))
        # decoder Dense output and bias, the same reordering
        k, b = data[npz_key("dec", 0, "kernel")], data[npz_key("dec", 0, "bias")]
        assert torch.equal(model.decoder.fc.weight[c * 441 + h * 21 + w, 3], torch.tensor(k[3, h * 1344 + w * 64 + c]))
        assert torch.equal(model.decoder.fc.bias[c * 441 + h * 21 + w], torch.tensor(b[h * 1344 + w * 64 + c]))


def test_strict_conversion_rejects_mismatches(tmp_path: Path) -> None:
    with np.load(WEIGHTS) as data:
        arrays = {k: data[k] for k in data.files}
    dropped = dict(arrays)
    key = npz_key("pred", 1, "bias")
    del dropped[key]
    np.savez(tmp_path / "dropped.npz", **dropped)
    model = CombinedVAE(4, "Breakout")
    before = {n: p.detach().clone() for n, p in model.named_parameters()}
    with pytest.raises(PaperWeightsError, match="pred/layer_with_weights-1/bias"):
        load_paper_weights(tmp_path / "dropped.npz", model)
    # a failed strict load leaves the model untouched
    assert all(torch.equal(p, before[n]) for n, p in model.named_parameters())
    # strict=False loads what is there
    filled = load_paper_weights(tmp_path / "dropped.npz", model, strict=False)
    assert "predictor.out.bias" not in filled and len(filled) == 23

    np.savez(tmp_path / "extra.npz", **arrays, **{"enc/layer_with_weights-6/kernel/.ATTRIBUTES/VARIABLE_VALUE": np.zeros(3)})
    with pytest.raises(PaperWeightsError, match="layer_with_weights-6"):
        load_paper_weights(tmp_path / "extra.npz", CombinedVAE(4, "Breakout"))

    with pytest.raises(PaperWeightsError, match=r"pred/layer_with_weights-1/kernel.*predictor\.out\.weight"):
        load_paper_weights(WEIGHTS, CombinedVAE(6, "Pong"))


def test_reconstruction_matches_mean_frame_baseline(paper_model: CombinedVAE, breakout_stacks: torch.Tensor) -> None:
    assert breakout_stacks.shape == (N_STACKS, 4, 84, 84) and breakout_stacks.dtype == torch.uint8
    x = CombinedVAE.scale(breakout_stacks)
    with torch.no_grad():
        mean, _ = paper_model.encoder(x)
        bce = recon_bce_per_sample(paper_model.decoder(mean), x).mean().item()
        # baseline: predict every stack by the per-pixel mean of the 100 stacks
        p = x.mean(dim=0, keepdim=True).clamp(1e-6, 1 - 1e-6).expand_as(x)
        baseline = recon_bce_per_sample(torch.logit(p), x).mean().item()
    assert 1_000 < baseline < 2_500, baseline  # README: 1,632 on SB3's frames
    assert abs(bce - baseline) <= 0.05 * baseline, (bce, baseline)
