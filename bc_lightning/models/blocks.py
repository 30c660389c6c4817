"""Network blocks shared by the three imitators (SPEC section 4).

All tensors are channels-first (PyTorch). The paper's shapes are channels-last, so the paper's
84x84x4 input is our (N, 4, 84, 84). Every block takes float32 input already scaled to [0, 1]
(see :meth:`bc_lightning.models.imitator_module.ImitatorModule.scale`) and never scales by itself.

Padding follows TensorFlow's "same" rule exactly, because the authors' trained weights
(``paper/weights/``) only fit that sampling grid:

* Conv2d: ``pad_total = max((ceil(n / s) - 1) * s + k - n, 0)``, with ``pad_total // 2`` before
  and the rest after. For 3x3 stride 2 on an even input that is 0 before and 1 after; for 3x3
  stride 1 it is 1 and 1.
* ConvTranspose2d: the output has ``n * s`` samples per axis, cut from the unpadded
  ``(n - 1) * s + k`` by dropping ``pad_total // 2`` before. For 3x3 stride 2 that keeps the
  first ``2n`` rows and columns; for 3x3 stride 1 it equals ``padding=1``.

Initialisation is Keras' default: Glorot-uniform kernels and zero biases.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

#: Spatial size of one frame and frames per stack.
FRAME = 84
STACK = 4
#: Encoder feature map after the three convolutions: (64, 21, 21) = 28,224 values.
ENC_CHANNELS = 64
ENC_SIZE = 21
ENC_FLAT = ENC_CHANNELS * ENC_SIZE * ENC_SIZE
#: NatureCNN feature map after its valid convolutions: (64, 7, 7) = 3,136 values.
CNN_FLAT = 64 * 7 * 7

_WEIGHTED = (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)


def _tf_same_pad(size: int, kernel: int, stride: int) -> tuple[int, int]:
    """TensorFlow "same" padding of one axis: (before, after) for a conv over ``size`` samples."""
    out = math.ceil(size / stride)
    total = max((out - 1) * stride + kernel - size, 0)
    return total // 2, total - total // 2


class SamePadConv2d(nn.Conv2d):
    """``nn.Conv2d`` with TensorFlow "same" padding (asymmetric where TF is asymmetric).

    Input (N, C_in, H, W) float; output (N, C_out, ceil(H / s), ceil(W / s)) float.
    The padding is computed from the input size at call time, then applied with ``F.pad`` so
    that the convolution itself runs with ``padding=0``.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1) -> None:
        super().__init__(in_channels, out_channels, kernel_size, stride=stride, padding=0)

    def forward(self, x: Tensor) -> Tensor:
        top, bottom = _tf_same_pad(x.shape[-2], self.kernel_size[0], self.stride[0])
        left, right = _tf_same_pad(x.shape[-1], self.kernel_size[1], self.stride[1])
        # F.pad takes the last axis first: (left, right, top, bottom).
        return super().forward(F.pad(x, (left, right, top, bottom)))


class SameConvTranspose2d(nn.ConvTranspose2d):
    """``nn.ConvTranspose2d`` with TensorFlow "same" output geometry.

    Input (N, C_in, H, W) float; output (N, C_out, H * s, W * s) float. The transposed conv runs
    unpadded (``(H - 1) * s + k`` samples per axis) and the TF window is cut from it: for 3x3
    stride 2 the first ``2H`` rows and columns, which is NOT what ``padding=1,
    output_padding=1`` keeps (that window starts one pixel later).
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1) -> None:
        super().__init__(in_channels, out_channels, kernel_size, stride=stride, padding=0)

    def forward(self, x: Tensor) -> Tensor:  # type: ignore[override]
        h, w = x.shape[-2], x.shape[-1]
        y = super().forward(x)
        out_h, out_w = h * self.stride[0], w * self.stride[1]
        top = max((h - 1) * self.stride[0] + self.kernel_size[0] - out_h, 0) // 2
        left = max((w - 1) * self.stride[1] + self.kernel_size[1] - out_w, 0) // 2
        return y[..., top : top + out_h, left : left + out_w]


def _glorot_limit(module: nn.Module) -> float:
    """Keras' Glorot-uniform bound sqrt(6 / (fan_in + fan_out)) with the layer's true fans.

    Conv2d weight is [out, in, kh, kw]; ConvTranspose2d weight is [in, out, kh, kw]; Linear is
    [out, in]. Only the sum of the fans enters the bound, so swapping them would not matter, but
    they are read from the layer's channel attributes rather than from the tensor's axes.
    """
    if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d)):
        receptive = module.kernel_size[0] * module.kernel_size[1]
        fan_in = module.in_channels * receptive
        fan_out = module.out_channels * receptive
    elif isinstance(module, nn.Linear):
        fan_in, fan_out = module.in_features, module.out_features
    else:  # pragma: no cover - only called on _WEIGHTED modules
        raise TypeError(f"no Glorot fans for {type(module).__name__}")
    return math.sqrt(6.0 / (fan_in + fan_out))


def keras_init_(root: nn.Module) -> None:
    """Initialise every Conv/ConvTranspose/Linear under ``root`` in place: Glorot-uniform, zero bias."""
    for m in root.modules():
        if isinstance(m, _WEIGHTED):
            bound = _glorot_limit(m)
            with torch.no_grad():
                m.weight.uniform_(-bound, bound)
                if m.bias is not None:
                    m.bias.zero_()


def kernel_l2(*modules: nn.Module) -> Tensor:
    """Sum of squared kernel weights of every Conv/ConvTranspose/Linear in ``modules``.

    Biases are excluded (the paper's L2 is on kernels only). Returns a float scalar tensor that
    carries gradients; 0 when there is no such layer.
    """
    total: Tensor | None = None
    for root in modules:
        for m in root.modules():
            if isinstance(m, _WEIGHTED):
                sq = m.weight.pow(2).sum()
                total = sq if total is None else total + sq
    if total is None:
        return torch.zeros(())
    return total


def sample_z(mean: Tensor, logvar: Tensor, eps: Tensor | None = None) -> Tensor:
    """Reparameterised sample z = mean + exp(0.5 * logvar) * eps, eps ~ N(0, I). Shapes (N, D).

    ``eps`` (N, D) float: the standard-normal noise to use; ``None`` draws it from torch's global
    RNG (training, where ``seed_everything`` seeds it). Evaluation passes its own noise.
    """
    if eps is None:
        eps = torch.randn_like(mean)
    return mean + torch.exp(0.5 * logvar) * eps.to(mean.device, mean.dtype)


class Encoder(nn.Module):
    """VAE encoder. (N, 4, 84, 84) float in [0, 1] -> (z_mean, z_logvar), each (N, latent_dim).

    conv1 3x3 s2 32 ReLU (N, 32, 42, 42) -> conv2 3x3 s2 64 ReLU (N, 64, 21, 21) ->
    conv3 3x3 s1 64 ReLU (N, 64, 21, 21) -> flatten in C,H,W order (N, 28224) ->
    fc 32 ReLU -> linear heads ``z_mean`` and ``z_logvar``.
    """

    def __init__(self, latent_dim: int = 32, hidden: int = 32) -> None:
        super().__init__()
        self.latent_dim = latent_dim
        self.conv1 = SamePadConv2d(STACK, 32, 3, stride=2)
        self.conv2 = SamePadConv2d(32, 64, 3, stride=2)
        self.conv3 = SamePadConv2d(64, ENC_CHANNELS, 3, stride=1)
        self.fc = nn.Linear(ENC_FLAT, hidden)
        self.z_mean = nn.Linear(hidden, latent_dim)
        self.z_logvar = nn.Linear(hidden, latent_dim)
        keras_init_(self)

    def features(self, x: Tensor) -> Tensor:
        """(N, 4, 84, 84) float -> (N, 28224) float, the channel-first flatten of conv3's output."""
        h = F.relu(self.conv1(x))
        h = F.relu(self.conv2(h))
        h = F.relu(self.conv3(h))
        return h.flatten(1)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        h = F.relu(self.fc(self.features(x)))
        return self.z_mean(h), self.z_logvar(h)


class Decoder(nn.Module):
    """VAE decoder. z (N, latent_dim) float -> reconstruction LOGITS (N, 4, 84, 84) float.

    fc 28224 ReLU -> reshape (N, 64, 21, 21) -> deconv1 3x3 s1 64 ReLU -> deconv2 3x3 s2 32 ReLU
    (N, 32, 42, 42) -> deconv3 3x3 s2 4 (N, 4, 84, 84). The paper's final sigmoid is left out:
    the loss uses BCE with logits, and ``torch.sigmoid`` of the output gives the image.
    """

    def __init__(self, latent_dim: int = 32) -> None:
        super().__init__()
        self.latent_dim = latent_dim
        self.fc = nn.Linear(latent_dim, ENC_FLAT)
        self.deconv1 = SameConvTranspose2d(ENC_CHANNELS, 64, 3, stride=1)
        self.deconv2 = SameConvTranspose2d(64, 32, 3, stride=2)
        self.deconv3 = SameConvTranspose2d(32, STACK, 3, stride=2)
        keras_init_(self)

    def forward(self, z: Tensor) -> Tensor:
        h = F.relu(self.fc(z)).view(-1, ENC_CHANNELS, ENC_SIZE, ENC_SIZE)
        h = F.relu(self.deconv1(h))
        h = F.relu(self.deconv2(h))
        return self.deconv3(h)


class Predictor(nn.Module):
    """Action predictor on the latent code. z (N, latent_dim) float -> logits (N, n_actions) float."""

    def __init__(self, latent_dim: int, n_actions: int, hidden: int = 32) -> None:
        super().__init__()
        self.fc = nn.Linear(latent_dim, hidden)
        self.out = nn.Linear(hidden, n_actions)
        keras_init_(self)

    def forward(self, z: Tensor) -> Tensor:
        return self.out(F.relu(self.fc(z)))


class NatureCNN(nn.Module):
    """The player's DQN architecture. (N, 4, 84, 84) float in [0, 1] -> logits (N, n_actions) float.

    conv1 8x8 s4 32 ReLU (N, 32, 20, 20) -> conv2 4x4 s2 64 ReLU (N, 64, 9, 9) ->
    conv3 3x3 s1 64 ReLU (N, 64, 7, 7) -> flatten (N, 3136) -> fc 512 ReLU -> out n_actions.
    All convolutions are "valid" (no padding).
    """

    def __init__(self, n_actions: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(STACK, 32, 8, stride=4)
        self.conv2 = nn.Conv2d(32, 64, 4, stride=2)
        self.conv3 = nn.Conv2d(64, 64, 3, stride=1)
        self.fc = nn.Linear(CNN_FLAT, 512)
        self.out = nn.Linear(512, n_actions)
        keras_init_(self)

    def features(self, x: Tensor) -> Tensor:
        """(N, 4, 84, 84) float -> (N, 3136) float."""
        h = F.relu(self.conv1(x))
        h = F.relu(self.conv2(h))
        h = F.relu(self.conv3(h))
        return h.flatten(1)

    def forward(self, x: Tensor) -> Tensor:
        return self.out(F.relu(self.fc(self.features(x))))
