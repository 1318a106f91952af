"""M-LSD-tiny (Gu et al., AAAI 2022) as a torch module whose state_dict is the published one.

The encoder is the first eleven layers of torchvision's MobileNetV2 with a 4-channel stem and
TensorFlow-style "SAME" padding on every stride-2 convolution; the decoder is blocks 12-16 of the
paper. The output is the 9-map tri-point (TP) tensor at half the input resolution: map 0 the
line-centre logit, maps 1-4 the start/end displacements in output-map pixels (see
``stairloc.inference.lines.mlsd`` for the decoding, which is numpy-only).

The published weights (Apache-2.0, not shipped with stairloc) load with ``strict=True``::

    model = MLSDTiny()
    model.load_state_dict(torch.load(path, weights_only=True), strict=True)
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.mobilenetv2 import InvertedResidual
from torchvision.ops.misc import Conv2dNormActivation

from stairloc.inference.common.errors import ModelFormatError

#: Layers of MobileNetV2 kept by M-LSD-tiny: (expansion t, channels c, repeats n, first stride s).
_MOBILENET_SETTINGS = ((1, 16, 1, 1), (6, 24, 2, 2), (6, 32, 3, 2), (6, 64, 4, 2))
#: Indices of ``features`` whose outputs feed the decoder (1/4, 1/8 and 1/16 resolution).
_TAPS = (3, 6, 10)


class SamePadConv2d(nn.Conv2d):
    """A stride-2 convolution with TensorFlow "SAME" padding: one zero pixel right and bottom.

    Subclassing keeps the parameter names of the plain ``nn.Conv2d`` it replaces.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(F.pad(x, (0, 1, 0, 1)))


def _same_pad(conv: nn.Conv2d) -> SamePadConv2d:
    new = SamePadConv2d(
        conv.in_channels,
        conv.out_channels,
        conv.kernel_size,
        stride=conv.stride,
        padding=0,
        dilation=conv.dilation,
        groups=conv.groups,
        bias=conv.bias is not None,
    )
    return new


class _Backbone(nn.Module):
    """MobileNetV2 ``features[0..10]`` with a 4-channel stem; returns the three decoder taps."""

    def __init__(self) -> None:
        super().__init__()
        layers: list[nn.Module] = [
            Conv2dNormActivation(4, 32, stride=2, norm_layer=nn.BatchNorm2d,
                                 activation_layer=nn.ReLU6)
        ]
        channels = 32
        for t, c, n, s in _MOBILENET_SETTINGS:
            for i in range(n):
                layers.append(InvertedResidual(channels, c, s if i == 0 else 1, expand_ratio=t))
                channels = c
        self.features = nn.Sequential(*layers)
        # Every stride-2 convolution pads "SAME" (right/bottom only), as the TF original did.
        self.features[0][0] = _same_pad(self.features[0][0])
        for layer in self.features[1:]:
            depthwise = layer.conv[1][0] if len(layer.conv) == 4 else layer.conv[0][0]
            if depthwise.stride == (2, 2):
                if len(layer.conv) == 4:
                    layer.conv[1][0] = _same_pad(depthwise)
                else:
                    layer.conv[0][0] = _same_pad(depthwise)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        taps = []
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i in _TAPS:
                taps.append(x)
        return taps[0], taps[1], taps[2]


def _conv_bn_relu(cin: int, cout: int, kernel: int = 1, dilation: int = 1) -> nn.Sequential:
    pad = dilation * (kernel - 1) // 2
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel, padding=pad, dilation=dilation, bias=True),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class _FuseBlock(nn.Module):
    """Blocks 12 and 14: 1x1 on both inputs, upsample the coarse one x2, concat (fine first)."""

    def __init__(self, coarse_in: int, fine_in: int, out: int) -> None:
        super().__init__()
        self.conv1 = _conv_bn_relu(coarse_in, out)
        self.conv2 = _conv_bn_relu(fine_in, out)

    def forward(self, coarse: torch.Tensor, fine: torch.Tensor) -> torch.Tensor:
        coarse = F.interpolate(self.conv1(coarse), scale_factor=2.0, mode="bilinear",
                               align_corners=True)
        return torch.cat([self.conv2(fine), coarse], dim=1)


class _ResidualBlock(nn.Module):
    """Blocks 13 and 15: a residual 3x3 conv, then a 3x3 conv that sets the width."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv1 = _conv_bn_relu(cin, cin, 3)
        self.conv2 = _conv_bn_relu(cin, cout, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv2(x + self.conv1(x))


class _HeadBlock(nn.Module):
    """Block 16: dilated 3x3, 3x3, then the 1x1 to 16 maps (only maps 7..15 are used)."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = _conv_bn_relu(64, 64, 3, dilation=5)
        self.conv2 = _conv_bn_relu(64, 64, 3)
        self.conv3 = nn.Conv2d(64, 16, 1, bias=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv3(self.conv2(self.conv1(x)))


class MLSDTiny(nn.Module):
    """M-LSD-tiny. Input (B, 4, H, W), normalised as ``mlsd_preprocess`` does; output
    (B, 9, H/2, W/2)."""

    def __init__(self) -> None:
        super().__init__()
        self.backbone = _Backbone()
        self.block12 = _FuseBlock(64, 32, 64)
        self.block13 = _ResidualBlock(128, 64)
        self.block14 = _FuseBlock(64, 24, 32)
        self.block15 = _ResidualBlock(64, 64)
        self.block16 = _HeadBlock()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c2, c3, c4 = self.backbone(x)
        x = self.block13(self.block12(c4, c3))
        x = self.block15(self.block14(x, c2))
        x = self.block16(x)[:, 7:, :, :]
        return F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=True)


def load_mlsd_tiny(path: str | Path) -> MLSDTiny:
    """Build M-LSD-tiny and load an official state_dict strictly; eval mode, on the CPU.

    Raises ModelFormatError naming the file when it is unreadable or not an M-LSD-tiny state_dict.
    """
    path = Path(path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ModelFormatError(
            f"{path}: no such file (expected an M-LSD-tiny .pth state_dict)") from None
    except Exception as exc:  # torch raises many kinds for truncated or foreign files
        raise ModelFormatError(f"{path}: not a readable torch state_dict ({exc})") from None
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise ModelFormatError(f"{path}: expected a state_dict (dict of tensors), "
                               f"found {type(state).__name__}")
    model = MLSDTiny()
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0] if str(exc) else "mismatch"
        raise ModelFormatError(f"{path}: not an M-LSD-tiny state_dict ({first})") from None
    return model.eval()
