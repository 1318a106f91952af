"""YOLOv5 v6 P5 detector in torch, built from an architecture dict (``configs/models/*.yaml``).

Module names match the official checkpoints (``model.{i}.conv``, ``.bn``, ``.cv1``, ``.m.{j}``...)
so that their weights load with ``strict=True``. The Detect head decodes as FORMATS.md states:
sigmoid of every output, ``xy = (2 s - 0.5 + grid) * stride``, ``wh = (2 s)^2 * anchor``, in
input pixels. Image tensors are (B, 3, H, W) RGB in [0, 1].
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import torch
from torch import nn

from stairloc.inference.common.errors import ConfigError
from stairloc.inference.common.yamlfile import read_yaml_mapping

MODELS_DIR = Path(__file__).resolve().parents[1] / "configs" / "models"
#: BatchNorm settings of the official models (eps 1e-3, momentum 0.03).
BN_EPS, BN_MOMENTUM = 1e-3, 0.03


def make_divisible(x: float, divisor: int = 8) -> int:
    """Round a channel count up to a multiple of ``divisor``."""
    return int(math.ceil(x / divisor) * divisor)


class Conv(nn.Module):
    """Conv2d (no bias) + BatchNorm + SiLU; 'same' padding for odd kernels unless given."""

    def __init__(self, c1: int, c2: int, k: int = 1, s: int = 1, p: int | None = None) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c1, c2, k, s, k // 2 if p is None else p, bias=False)
        self.bn = nn.BatchNorm2d(c2, eps=BN_EPS, momentum=BN_MOMENTUM)
        self.act = nn.SiLU()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    """1x1 then 3x3 Conv, with a residual add when ``shortcut`` and the widths agree."""

    def __init__(self, c1: int, c2: int, shortcut: bool = True, e: float = 0.5) -> None:
        super().__init__()
        hidden = int(c2 * e)
        self.cv1 = Conv(c1, hidden, 1, 1)
        self.cv2 = Conv(hidden, c2, 3, 1)
        self.add = shortcut and c1 == c2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C3(nn.Module):
    """CSP block with three convs: cv3(cat(m(cv1(x)), cv2(x)))."""

    def __init__(self, c1: int, c2: int, n: int = 1, shortcut: bool = True,
                 e: float = 0.5) -> None:
        super().__init__()
        hidden = int(c2 * e)
        self.cv1 = Conv(c1, hidden, 1, 1)
        self.cv2 = Conv(c1, hidden, 1, 1)
        self.cv3 = Conv(2 * hidden, c2, 1)
        self.m = nn.Sequential(*(Bottleneck(hidden, hidden, shortcut, e=1.0) for _ in range(n)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.cv3(torch.cat((self.m(self.cv1(x)), self.cv2(x)), 1))


class SPPF(nn.Module):
    """Spatial pyramid pooling, fast: three chained k x k max-pools, concatenated."""

    def __init__(self, c1: int, c2: int, k: int = 5) -> None:
        super().__init__()
        hidden = c1 // 2
        self.cv1 = Conv(c1, hidden, 1, 1)
        self.cv2 = Conv(hidden * 4, c2, 1, 1)
        self.m = nn.MaxPool2d(kernel_size=k, stride=1, padding=k // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.cv1(x)
        y1 = self.m(x)
        y2 = self.m(y1)
        return self.cv2(torch.cat((x, y1, y2, self.m(y2)), 1))


class Concat(nn.Module):
    def __init__(self, dim: int = 1) -> None:
        super().__init__()
        self.d = dim

    def forward(self, xs: list[torch.Tensor]) -> torch.Tensor:
        return torch.cat(xs, self.d)


class Detect(nn.Module):
    """Per level a 1x1 conv to ``na * (5 + nc)`` maps; in eval mode also the decoding.

    ``anchors`` is a buffer (nl, na, 2) in stride units (the official layout); the strides are set
    by :class:`YoloV5` after a probe forward pass.
    """

    def __init__(self, nc: int, anchors: list[list[float]], ch: list[int]) -> None:
        super().__init__()
        self.nc, self.no = nc, nc + 5
        self.nl, self.na = len(anchors), len(anchors[0]) // 2
        self.register_buffer("anchors", torch.tensor(anchors, dtype=torch.float32)
                             .view(self.nl, -1, 2))
        self.register_buffer("stride", torch.ones(self.nl), persistent=False)
        self.m = nn.ModuleList(nn.Conv2d(c, self.no * self.na, 1) for c in ch)

    def raw(self, xs: list[torch.Tensor]) -> list[torch.Tensor]:
        """Training outputs: per level (B, na, ny, nx, 5 + nc) logits."""
        out = []
        for i, x in enumerate(xs):
            y = self.m[i](x)
            b, _, ny, nx = y.shape
            out.append(y.view(b, self.na, self.no, ny, nx).permute(0, 1, 3, 4, 2).contiguous())
        return out

    def decode(self, raw: list[torch.Tensor]) -> torch.Tensor:
        """(B, N, 5 + nc): cx, cy, w, h in input pixels, objectness, class scores."""
        rows = []
        for i, p in enumerate(raw):
            b, na, ny, nx, no = p.shape
            ys = torch.arange(ny, device=p.device, dtype=p.dtype)
            xs = torch.arange(nx, device=p.device, dtype=p.dtype)
            gy, gx = torch.meshgrid(ys, xs, indexing="ij")
            grid = torch.stack((gx, gy), -1).view(1, 1, ny, nx, 2)
            anchor_px = (self.anchors[i] * self.stride[i]).to(p.dtype).view(1, na, 1, 1, 2)
            s = p.sigmoid()
            xy = (s[..., :2] * 2 - 0.5 + grid) * self.stride[i]
            wh = (s[..., 2:4] * 2) ** 2 * anchor_px
            rows.append(torch.cat((xy, wh, s[..., 4:]), -1).view(b, -1, no))
        return torch.cat(rows, 1)

    def forward(self, xs: list[torch.Tensor]):
        raw = self.raw(xs)
        return raw if self.training else self.decode(raw)


_MODULES = {"Conv": Conv, "C3": C3, "SPPF": SPPF, "Concat": Concat, "Detect": Detect,
            "nn.Upsample": nn.Upsample, "Upsample": nn.Upsample}


def _resolve_arg(a: Any, arch: dict) -> Any:
    if a == "None":
        return None
    if isinstance(a, str) and a in ("nc", "anchors"):
        return arch[a]
    return a


def check_arch(arch: dict, source: str) -> dict:
    """Validate an architecture dict; ConfigError naming the field otherwise."""
    for key in ("nc", "depth_multiple", "width_multiple", "anchors", "backbone", "head"):
        if key not in arch:
            raise ConfigError(f"{source}: missing key '{key}' (a YOLOv5 architecture needs nc, "
                              "depth_multiple, width_multiple, anchors, backbone, head)")
    if not isinstance(arch["nc"], int) or arch["nc"] < 1:
        raise ConfigError(f"{source}: nc: expected a positive integer, got {arch['nc']!r}")
    anchors = arch["anchors"]
    if (not isinstance(anchors, list) or not anchors
            or any(not isinstance(a, list) or len(a) % 2 or len(a) != len(anchors[0])
                   for a in anchors)):
        raise ConfigError(f"{source}: anchors: expected a list of equal-length [w, h, ...] lists")
    for part in ("backbone", "head"):
        for i, layer in enumerate(arch[part]):
            if not isinstance(layer, list) or len(layer) != 4:
                raise ConfigError(f"{source}: {part}[{i}]: expected [from, repeats, module, args]")
            if layer[2] not in _MODULES:
                raise ConfigError(f"{source}: {part}[{i}]: unknown module {layer[2]!r} "
                                  f"(expected one of {', '.join(sorted(_MODULES))})")
    return arch


def build_layers(arch: dict) -> tuple[nn.Sequential, list[int]]:
    """The layer list of an architecture dict -> (nn.Sequential, indices whose outputs are kept)."""
    gd, gw = arch["depth_multiple"], arch["width_multiple"]
    ch = [3]
    layers, keep = [], []
    for i, (frm, n, name, args) in enumerate(arch["backbone"] + arch["head"]):
        cls = _MODULES[name]
        args = [_resolve_arg(a, arch) for a in args]
        n = max(round(n * gd), 1) if n > 1 else n
        if cls in (Conv, C3, SPPF):
            c1, c2 = ch[frm], make_divisible(args[0] * gw)
            args = [c1, c2, *args[1:]]
            if cls is C3:
                args.insert(2, n)
                n = 1
        elif cls is Concat:
            c2 = sum(ch[f] for f in frm)
        elif cls is Detect:
            args = [args[0], args[1], [ch[f] for f in frm]]
            c2 = 0
        else:
            c2 = ch[frm]
        module = nn.Sequential(*(cls(*args) for _ in range(n))) if n > 1 else cls(*args)
        module.f, module.i = frm, i
        keep.extend(f % i for f in ([frm] if isinstance(frm, int) else frm) if f != -1)
        layers.append(module)
        ch = ch + [c2] if i else [c2]
    return nn.Sequential(*layers), sorted(set(keep))


class YoloV5(nn.Module):
    """A YOLOv5 P5 detector. ``forward`` gives raw per-level logits in training mode and decoded
    rows (B, N, 5 + nc) in eval mode; ``names`` are the class names."""

    def __init__(self, arch: dict, names: list[str] | None = None) -> None:
        super().__init__()
        self.arch = copy.deepcopy(arch)
        self.model, self.save = build_layers(self.arch)
        nc = self.arch["nc"]
        self.names = list(names) if names else [f"class{i}" for i in range(nc)]
        if len(self.names) != nc:
            raise ConfigError(f"{len(self.names)} class names for nc={nc}")
        head = self.detect
        with torch.no_grad():
            self.train()
            probe = self._forward_layers(torch.zeros(1, 3, 256, 256))
        head.stride.copy_(torch.tensor([256.0 / p.shape[-2] for p in probe]))
        head.anchors.div_(head.stride.view(-1, 1, 1))  # the YAML gives pixels
        self.initialize_biases()

    @property
    def detect(self) -> Detect:
        return self.model[-1]

    @property
    def stride(self) -> torch.Tensor:
        return self.detect.stride

    @property
    def nc(self) -> int:
        return self.detect.nc

    def _forward_layers(self, x: torch.Tensor):
        outputs: list[torch.Tensor | None] = []
        for m in self.model:
            if m.f != -1:
                x = outputs[m.f] if isinstance(m.f, int) else [x if j == -1 else outputs[j]
                                                                 for j in m.f]
            x = m(x)
            outputs.append(x if m.i in self.save else None)
        return x

    def forward(self, x: torch.Tensor):
        return self._forward_layers(x)

    def forward_with_raw(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """(decoded (B, N, 5 + nc), the head's raw level outputs) in one pass: validation
        needs both, the boxes for its metrics and the raw outputs for its losses."""
        head = self.detect
        was = head.training
        head.train(True)              # the head alone: it then returns its raw outputs
        try:
            raw = self._forward_layers(x)
        finally:
            head.train(was)
        return head.decode(raw), raw

    def initialize_biases(self) -> None:
        """Objectness and class priors for training from scratch (about 8 objects per 640x640
        image, class probability 0.6 / nc), as YOLOv5 initialises them."""
        head = self.detect
        for conv, s in zip(head.m, head.stride.tolist(), strict=True):
            b = conv.bias.detach().view(head.na, -1)
            b[:, 4] = math.log(8 / (640 / s) ** 2)
            b[:, 5:] = math.log(0.6 / (head.nc - 0.99))
            conv.bias.data.copy_(b.view(-1))

    @torch.no_grad()
    def fuse(self) -> YoloV5:
        """Fold every BatchNorm into its convolution (inference only; in place)."""
        for m in self.modules():
            if isinstance(m, Conv) and isinstance(m.bn, nn.BatchNorm2d):
                m.conv = fuse_conv_bn(m.conv, m.bn)
                m.bn = nn.Identity()
        return self


def fuse_conv_bn(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """One Conv2d computing bn(conv(x)) with BN's running statistics."""
    fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride,
                      conv.padding, conv.dilation, conv.groups, bias=True).to(conv.weight.device)
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    fused.weight.copy_(conv.weight * scale.view(-1, 1, 1, 1))
    bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
    fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
    return fused


def load_arch(cfg: str | Path, nc: int | None = None) -> dict:
    """An architecture by packaged name (``yolov5n``, ``yolov5s``, ``yolov5m``) or YAML path."""
    path = Path(cfg)
    if not path.suffix and not path.exists():
        path = MODELS_DIR / f"{cfg}.yaml"
        if not path.exists():
            known = ", ".join(sorted(p.stem for p in MODELS_DIR.glob("*.yaml")))
            raise ConfigError(f"--cfg {cfg}: no such model (expected {known} or a YAML path)")
    arch = check_arch(read_yaml_mapping(path, "a model architecture", ConfigError), str(path))
    if nc is not None:
        arch["nc"] = nc
    return arch


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
