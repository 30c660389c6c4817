"""Load the authors' trained Keras weights (``paper/weights/*.npz``) into a :class:`CombinedVAE`.

The npz keys are ``{enc|dec|pred}/layer_with_weights-{i}/{kernel|bias}/.ATTRIBUTES/VARIABLE_VALUE``
in layer order (``paper/weights/README.md``). Layouts and what the conversion does to them:

=====  ===  =====================  =====================  ===================================
part   i    our layer              Keras kernel           to PyTorch
=====  ===  =====================  =====================  ===================================
enc    0-2  encoder.conv1..conv3   [kh, kw, in, out]      permute(3, 2, 0, 1) -> [out, in, kh, kw]
enc    3    encoder.fc             [28224 (H,W,C), 32]    input axis H,W,C -> C,H,W, transpose
enc    4    encoder.z_mean         [32, 32]               transpose
enc    5    encoder.z_logvar       [32, 32]               transpose
dec    0    decoder.fc             [32, 28224 (H,W,C)]    output axis (and bias) H,W,C -> C,H,W, transpose
dec    1-3  decoder.deconv1..3     [kh, kw, out, in]      permute(3, 2, 0, 1) -> [in, out, kh, kw]
pred   0-1  predictor.fc, .out     [in, out]              transpose
=====  ===  =====================  =====================  ===================================

The 28,224 axis needs the permutation because Keras flattens/reshapes the (21, 21, 64) feature
map channels-last while our encoder flattens and our decoder reshapes (64, 21, 21) channels-first.
No kernel flip is needed: TF and PyTorch convolutions are both cross-correlations, and both
transposed convolutions are the gradients of those. The weights fit only with TensorFlow's
"same" padding, which :mod:`bc_lightning.models.blocks` implements.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from bc_lightning.models.blocks import ENC_CHANNELS, ENC_FLAT, ENC_SIZE
from bc_lightning.models.combined import CombinedVAE

log = logging.getLogger(__name__)

#: (npz part, layer index, our submodule path, conversion kind), in the authors' layer order.
LAYERS: tuple[tuple[str, int, str, str], ...] = (
    ("enc", 0, "encoder.conv1", "conv"),
    ("enc", 1, "encoder.conv2", "conv"),
    ("enc", 2, "encoder.conv3", "conv"),
    ("enc", 3, "encoder.fc", "dense_in_hwc"),
    ("enc", 4, "encoder.z_mean", "dense"),
    ("enc", 5, "encoder.z_logvar", "dense"),
    ("dec", 0, "decoder.fc", "dense_out_hwc"),
    ("dec", 1, "decoder.deconv1", "deconv"),
    ("dec", 2, "decoder.deconv2", "deconv"),
    ("dec", 3, "decoder.deconv3", "deconv"),
    ("pred", 0, "predictor.fc", "dense"),
    ("pred", 1, "predictor.out", "dense"),
)


class PaperWeightsError(ValueError):
    """An npz file does not match the model: a missing, unused or mis-shaped array."""


def npz_key(part: str, index: int, name: str) -> str:
    """The authors' checkpoint key of one variable, ``name`` being ``kernel`` or ``bias``."""
    return f"{part}/layer_with_weights-{index}/{name}/.ATTRIBUTES/VARIABLE_VALUE"


def _hwc_to_chw(a: Tensor, axis: int) -> Tensor:
    """Reorder a 28,224-long axis of ``a`` from H,W,C (21, 21, 64) to C,H,W (64, 21, 21) order."""
    a = a.movedim(axis, 0)
    rest = a.shape[1:]
    a = a.reshape(ENC_SIZE, ENC_SIZE, ENC_CHANNELS, *rest).permute(2, 0, 1, *range(3, 3 + len(rest)))
    return a.reshape(ENC_FLAT, *rest).movedim(0, axis)


def convert_kernel(kind: str, kernel: np.ndarray) -> Tensor:
    """One Keras kernel -> the PyTorch ``weight`` of our layer (see the module table)."""
    k = torch.from_numpy(np.asarray(kernel, dtype=np.float32))
    if kind in ("conv", "deconv"):
        if k.ndim != 4:
            raise PaperWeightsError(f"a {kind} kernel must be 4-D, got shape {tuple(k.shape)}")
        # conv: [kh, kw, in, out] -> [out, in, kh, kw]; deconv: [kh, kw, out, in] -> [in, out, kh, kw]
        return k.permute(3, 2, 0, 1).contiguous()
    if k.ndim != 2:
        raise PaperWeightsError(f"a dense kernel must be 2-D, got shape {tuple(k.shape)}")
    if kind == "dense_in_hwc":
        k = _hwc_to_chw(k, 0)  # [in, out]: the input axis is the flattened feature map
    elif kind == "dense_out_hwc":
        k = _hwc_to_chw(k, 1)  # [in, out]: the output axis is reshaped into the feature map
    elif kind != "dense":
        raise ValueError(f"unknown conversion kind {kind!r}")
    return k.t().contiguous()  # Keras [in, out] -> nn.Linear [out, in]


def convert_bias(kind: str, bias: np.ndarray) -> Tensor:
    """One Keras bias -> our ``bias``; only the decoder's first Dense needs its axis reordered."""
    b = torch.from_numpy(np.asarray(bias, dtype=np.float32))
    if kind == "dense_out_hwc":
        if b.shape != (ENC_FLAT,):
            raise PaperWeightsError(f"the decoder's first bias must have shape ({ENC_FLAT},), got {tuple(b.shape)}")
        b = _hwc_to_chw(b, 0)
    return b.contiguous()


def _check_shape(target: nn.Parameter, value: Tensor, key: str, param_name: str) -> None:
    if tuple(value.shape) != tuple(target.shape):
        raise PaperWeightsError(
            f"{key} converts to shape {tuple(value.shape)}, but {param_name} has shape {tuple(target.shape)}"
        )


def load_paper_weights(npz_path: str | Path, model: CombinedVAE, strict: bool = True) -> list[str]:
    """Copy the authors' Keras weights from ``npz_path`` into ``model`` in place.

    Args:
        npz_path: an npz with the keys described in the module docstring.
        model: a CombinedVAE whose ``latent_dim``/``n_actions`` match the weights (32 and the
            game's action count for the published Breakout file).
        strict: require every npz array to be used exactly once and every parameter of the
            model to be filled. With ``strict=False`` missing and extra arrays are skipped
            (and logged); a shape mismatch always raises.

    Returns:
        The names of the model parameters that were filled, for example ``encoder.conv1.weight``.

    Raises:
        PaperWeightsError (a ValueError) naming the offending key or parameter.
    """
    if not isinstance(model, CombinedVAE):
        raise TypeError(f"the paper's weights are a Combined VAE/Predictor, not a {type(model).__name__}")
    params = dict(model.named_parameters())
    staged: dict[str, Tensor] = {}
    used: set[str] = set()
    missing: list[str] = []
    with np.load(npz_path) as data:
        available = set(data.files)
        for part, index, module_path, kind in LAYERS:
            for name, convert in (("kernel", convert_kernel), ("bias", convert_bias)):
                key = npz_key(part, index, name)
                param_name = f"{module_path}.{'weight' if name == 'kernel' else 'bias'}"
                if key not in available:
                    missing.append(key)
                    continue
                if key in used:  # pragma: no cover - LAYERS lists each key once
                    raise PaperWeightsError(f"{key} would be used twice")
                if param_name not in params:
                    raise PaperWeightsError(f"{key} maps to {param_name}, which the model does not have")
                value = convert(kind, data[key])
                _check_shape(params[param_name], value, key, param_name)
                staged[param_name] = value
                used.add(key)
    unused = sorted(available - used)
    unfilled = sorted(set(params) - set(staged))
    if strict and (missing or unused or unfilled):
        problems = []
        if missing:
            problems.append(f"missing from the npz: {', '.join(missing)}")
        if unused:
            problems.append(f"npz arrays not used: {', '.join(unused)}")
        if unfilled:
            problems.append(f"model parameters not filled: {', '.join(unfilled)}")
        raise PaperWeightsError(f"{npz_path} does not match the CombinedVAE: " + "; ".join(problems))
    # Copy only once everything checked out, so a failed strict load leaves the model untouched.
    with torch.no_grad():
        for param_name, value in staged.items():
            target = params[param_name]
            target.copy_(value.to(dtype=target.dtype, device=target.device))
    filled = list(staged)
    for what, names in (("missing", missing), ("unused", unused), ("unfilled", unfilled)):
        if names:
            log.warning("load_paper_weights(strict=False): %s: %s", what, ", ".join(names))
    log.info("Loaded %d tensors from %s", len(filled), npz_path)
    return filled
