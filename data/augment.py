"""Batched photometric augmentation and horizontal flip on the training device (torch + kornia).

Input: uint8 images (B, 3, S, S) RGB and targets (n, 6) ``image class cx cy w h`` normalised, as
:func:`stairloc.data.loader.collate_train` makes them. Output: float images in [0, 1] and the
targets (only the flip moves boxes). Each augmentation picks its images with its probability and
draws its strength per image from a ``torch.Generator``, so a run is reproducible from its seed.
"""

from __future__ import annotations

import math

import kornia
import torch

from stairloc.data.augment_config import AugmentConfig


def _uniform(n: int, lo: float, hi: float, g: torch.Generator, device) -> torch.Tensor:
    return (torch.rand(n, generator=g) * (hi - lo) + lo).to(device)


def _chosen(n: int, p: float, g: torch.Generator) -> torch.Tensor:
    return torch.rand(n, generator=g) < p


def fliplr(images: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor
           ) -> tuple[torch.Tensor, torch.Tensor]:
    """Mirror the images where ``mask`` (B,) is set, and their boxes (cx -> 1 - cx)."""
    m = mask.to(images.device)
    images = torch.where(m.view(-1, 1, 1, 1), images.flip(-1), images)
    targets = targets.clone()
    hit = m[targets[:, 0].long()] if len(targets) else torch.zeros(0, dtype=torch.bool)
    targets[hit, 2] = 1 - targets[hit, 2]
    return images, targets


def hsv_jitter(x: torch.Tensor, dh: torch.Tensor, gs: torch.Tensor, gv: torch.Tensor
               ) -> torch.Tensor:
    """Shift hue by ``dh`` (fraction of the circle) and scale saturation and value, per image."""
    hsv = kornia.color.rgb_to_hsv(x)
    h = torch.remainder(hsv[:, 0] + dh.view(-1, 1, 1) * 2 * math.pi, 2 * math.pi)
    s = (hsv[:, 1] * gs.view(-1, 1, 1)).clamp(0, 1)
    v = (hsv[:, 2] * gv.view(-1, 1, 1)).clamp(0, 1)
    return kornia.color.hsv_to_rgb(torch.stack((h, s, v), 1)).clamp(0, 1)


def exposure(x: torch.Tensor, gamma: torch.Tensor, brightness: torch.Tensor,
             contrast: torch.Tensor) -> torch.Tensor:
    """Gamma (> 1 darkens), then contrast about the image mean, then a brightness shift."""
    y = kornia.enhance.adjust_gamma(x, gamma)
    mean = y.mean(dim=(1, 2, 3), keepdim=True)
    y = (y - mean) * contrast.view(-1, 1, 1, 1) + mean + brightness.view(-1, 1, 1, 1)
    return y.clamp(0, 1)


def polygon_masks(vertices: torch.Tensor, count: torch.Tensor, size: int) -> torch.Tensor:
    """(B, S, S) masks of polygons (B, K, 2) in pixels, using the first ``count[b]`` vertices
    (even-odd rule)."""
    device = vertices.device
    ys, xs = torch.meshgrid(torch.arange(size, device=device, dtype=torch.float32) + 0.5,
                            torch.arange(size, device=device, dtype=torch.float32) + 0.5,
                            indexing="ij")
    b, k, _ = vertices.shape
    inside = torch.zeros(b, size, size, dtype=torch.bool, device=device)
    idx = torch.arange(k, device=device)
    for j in range(k):
        nxt = torch.where(j + 1 < count, torch.full_like(count, j + 1), torch.zeros_like(count))
        p0 = vertices[:, j]
        p1 = vertices[torch.arange(b), nxt.clamp(max=k - 1)]
        active = (idx[j] < count).view(-1, 1, 1)
        y0, y1 = p0[:, 1].view(-1, 1, 1), p1[:, 1].view(-1, 1, 1)
        x0, x1 = p0[:, 0].view(-1, 1, 1), p1[:, 0].view(-1, 1, 1)
        crosses = (y0 > ys) != (y1 > ys)
        x_at = x0 + (ys - y0) * (x1 - x0) / torch.where(y1 == y0, torch.ones_like(y1), y1 - y0)
        inside ^= crosses & (xs < x_at) & active
    return inside


def shadows(x: torch.Tensor, g: torch.Tensor, strength: torch.Tensor, vmin: int, vmax: int,
            softness: float) -> torch.Tensor:
    """Darken one random soft-edged polygon per image by ``strength`` (B,)."""
    b, _, s, _ = x.shape
    count = torch.randint(vmin, vmax + 1, (b,), generator=g)
    centre = torch.rand(b, 1, 2, generator=g) * s
    angles = torch.sort(torch.rand(b, vmax, generator=g) * 2 * math.pi, dim=1).values
    radii = (0.15 + 0.6 * torch.rand(b, vmax, generator=g)) * s
    verts = centre + radii.unsqueeze(-1) * torch.stack((angles.cos(), angles.sin()), -1)
    mask = polygon_masks(verts.to(x.device), count.to(x.device), s).float().unsqueeze(1)
    sigma = max(softness * s, 0.5)
    ksize = 2 * math.ceil(3 * sigma) + 1
    mask = kornia.filters.gaussian_blur2d(mask, (ksize, ksize), (sigma, sigma))
    return x * (1 - strength.view(-1, 1, 1, 1) * mask)


def disk_kernel(radius: int, device) -> torch.Tensor:
    """A normalised disk (defocus) kernel (1, 2r+1, 2r+1)."""
    r = torch.arange(-radius, radius + 1, device=device, dtype=torch.float32)
    k = ((r.view(-1, 1) ** 2 + r.view(1, -1) ** 2) <= radius ** 2 + 0.5).float()
    return (k / k.sum()).unsqueeze(0)


class DeviceAugment:
    """The flip and photometric augmentations of a training config, for whole batches."""

    def __init__(self, cfg: AugmentConfig) -> None:
        self.cfg = cfg

    def __call__(self, images: torch.Tensor, targets: torch.Tensor, g: torch.Generator
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        cfg, dev = self.cfg, images.device
        x = images.float() / 255.0
        n = len(x)
        targets = targets.to(dev)
        x, targets = fliplr(x, targets, _chosen(n, cfg.fliplr.p, g))
        sel = _chosen(n, cfg.hsv.p, g).to(dev)
        if sel.any():
            c = cfg.hsv
            dh = _uniform(n, -c.h, c.h, g, dev)
            gs = _uniform(n, 1 - c.s, 1 + c.s, g, dev)
            gv = _uniform(n, 1 - c.v, 1 + c.v, g, dev)
            x = torch.where(sel.view(-1, 1, 1, 1), hsv_jitter(x, dh, gs, gv), x)
        sel = _chosen(n, cfg.exposure.p, g).to(dev)
        if sel.any():
            c = cfg.exposure
            log_g = _uniform(n, math.log(c.gamma_min), math.log(c.gamma_max), g, dev)
            y = exposure(x, log_g.exp(), _uniform(n, -c.brightness, c.brightness, g, dev),
                         _uniform(n, 1 - c.contrast, 1 + c.contrast, g, dev))
            x = torch.where(sel.view(-1, 1, 1, 1), y, x)
        sel = _chosen(n, cfg.shadow.p, g).to(dev)
        if sel.any():
            c = cfg.shadow
            y = shadows(x, g, _uniform(n, c.strength_min, c.strength_max, g, dev),
                        c.vertices_min, c.vertices_max, c.softness)
            x = torch.where(sel.view(-1, 1, 1, 1), y, x)
        sel = _chosen(n, cfg.blur.p, g).to(dev)
        if sel.any():
            c = cfg.blur
            if torch.rand(1, generator=g).item() < 0.5:
                k = int(torch.randint(c.motion_min, c.motion_max + 1, (1,), generator=g)) | 1
                angle = _uniform(n, 0.0, 180.0, g, dev)
                y = kornia.filters.motion_blur(x, k, angle, torch.zeros(n, device=dev))
            else:
                r = int(torch.randint(c.defocus_min, c.defocus_max + 1, (1,), generator=g))
                y = kornia.filters.filter2d(x, disk_kernel(r, dev))
            x = torch.where(sel.view(-1, 1, 1, 1), y, x)
        sel = _chosen(n, cfg.noise.p, g).to(dev)
        if sel.any():
            std = _uniform(n, 0.0, cfg.noise.std, g, dev).view(-1, 1, 1, 1)
            noise = torch.randn(x.shape, generator=g).to(dev) * std
            x = torch.where(sel.view(-1, 1, 1, 1), (x + noise).clamp(0, 1), x)
        return x, targets
