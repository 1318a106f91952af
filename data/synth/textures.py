"""Procedural materials evaluated at world-space surface points (numpy only, deterministic).

Each material maps hit points (N, 3) in metres, their normals and a per-scene seed to an albedo
(N, 3) in [0, 1]: value noise at several scales, plus a low-frequency dirt layer. Dark albedo and
shiny materials also make depth holes (see :mod:`.sensor`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The lattice hash's per-axis primes.
_PX, _PY, _PZ = np.uint32(73856093), np.uint32(19349663), np.uint32(83492791)


def _seed_word(seed: int) -> np.uint32:
    return np.uint32((seed * 2654435761) & 0xFFFFFFFF)


def _hash(x: np.ndarray, y: np.ndarray, z: np.ndarray, seed: int) -> np.ndarray:
    """A pseudo-random value in [0, 1] per integer lattice point (uint32 arithmetic); what
    :func:`value_noise` evaluates at the corners around each point."""
    return _mix((x * _PX) ^ (y * _PY) ^ (z * _PZ) ^ _seed_word(seed))


def _mix(h: np.ndarray) -> np.ndarray:
    """The last rounds of :func:`_hash`, on the xor of its products and seed word."""
    h = (h ^ (h >> np.uint32(13))) * np.uint32(1274126177)
    h ^= h >> np.uint32(16)
    return (h & np.uint32(0xFFFFFF)).astype(np.float32) * np.float32(1.0 / 0xFFFFFF)


def value_noise(p: np.ndarray, scale: float, seed: int) -> np.ndarray:
    """Smooth noise in [0, 1] at points (N, 3), features about ``scale`` metres across.

    The lattice hash of :func:`_hash` at the 8 corners around each point, with each axis'
    two products computed once (the same values, a third of the multiplications)."""
    q = (np.asarray(p, dtype=np.float64) / scale).astype(np.float32)
    fl = np.floor(q)
    f = q - fl
    f = f * f * (3.0 - 2.0 * f)
    i = fl.astype(np.int64).astype(np.uint32)          # wraps negatives: fine for hashing
    one = np.uint32(1)
    seed_word = _seed_word(seed)
    hx = [i[:, 0] * _PX, (i[:, 0] + one) * _PX]
    hy = [i[:, 1] * _PY, (i[:, 1] + one) * _PY]
    hz = [(i[:, 2] * _PZ) ^ seed_word, ((i[:, 2] + one) * _PZ) ^ seed_word]
    out = np.zeros(len(q), dtype=np.float32)
    for dx in (0, 1):
        wx = f[:, 0] if dx else 1 - f[:, 0]
        for dy in (0, 1):
            wxy = wx * (f[:, 1] if dy else 1 - f[:, 1])
            hxy = hx[dx] ^ hy[dy]
            for dz in (0, 1):
                w = wxy * (f[:, 2] if dz else 1 - f[:, 2])
                out += w * _mix(hxy ^ hz[dz])
    return out.astype(np.float64)


def fbm(p: np.ndarray, scale: float, seed: int, octaves: int = 2) -> np.ndarray:
    """Fractal sum of value noise, in [0, 1]."""
    total, amp, norm = np.zeros(len(p)), 1.0, 0.0
    for o in range(octaves):
        total += amp * value_noise(p, scale / 2**o, seed + 101 * o)
        norm += amp
        amp *= 0.5
    return total / norm


@dataclass(frozen=True)
class Material:
    """A named surface: base colour, pattern, dirt, and how it affects the depth camera."""

    name: str
    base: tuple[float, float, float]
    variation: float        # how much the pattern changes brightness
    pattern_scale_m: float
    pattern: str            # 'noise', 'grain', 'blotch', 'fibre', 'flat'
    shiny: bool = False     # specular: depth holes near the mirror direction


MATERIALS = {
    "concrete": Material("concrete", (0.56, 0.55, 0.52), 0.25, 0.08, "noise"),
    "wood": Material("wood", (0.52, 0.36, 0.22), 0.35, 0.015, "grain"),
    "stone": Material("stone", (0.60, 0.58, 0.55), 0.40, 0.12, "blotch"),
    "carpet": Material("carpet", (0.45, 0.20, 0.18), 0.20, 0.004, "fibre"),
    "metal": Material("metal", (0.35, 0.42, 0.48), 0.08, 0.3, "flat", shiny=True),
    "plaster": Material("plaster", (0.80, 0.78, 0.72), 0.10, 0.2, "noise"),
    "tiles": Material("tiles", (0.70, 0.68, 0.64), 0.15, 0.3, "noise"),
    "asphalt": Material("asphalt", (0.25, 0.25, 0.26), 0.30, 0.02, "fibre"),
    "grass": Material("grass", (0.22, 0.36, 0.14), 0.45, 0.03, "blotch"),
    "foliage": Material("foliage", (0.16, 0.30, 0.10), 0.50, 0.05, "blotch"),
    "cloth": Material("cloth", (0.20, 0.22, 0.35), 0.20, 0.05, "noise"),
}


def shade_albedo(material: Material, points: np.ndarray, normals: np.ndarray, seed: int,
                 tint: tuple[float, float, float] = (1.0, 1.0, 1.0), dirt: float = 0.0
                 ) -> np.ndarray:
    """Albedo (N, 3) of ``material`` at world points (N, 3) with unit normals (N, 3)."""
    p = np.asarray(points, dtype=np.float64)
    base = np.asarray(material.base) * np.asarray(tint)
    if material.pattern == "grain":
        # Wood: stretched noise along the board (world x) gives stripes.
        q = p * np.array([0.08, 1.0, 1.0])
        g = fbm(q, material.pattern_scale_m, seed)
        v = 0.5 + 0.5 * np.sin(2 * np.pi * g * 6)
    elif material.pattern == "blotch":
        v = np.round(fbm(p, material.pattern_scale_m, seed, 2) * 4) / 4
    elif material.pattern == "fibre":
        v = value_noise(p, material.pattern_scale_m, seed)
    elif material.pattern == "flat":
        v = 0.5 + 0.2 * (value_noise(p, material.pattern_scale_m, seed) - 0.5)
    else:
        v = fbm(p, material.pattern_scale_m, seed)
    brightness = 1.0 + material.variation * (v - 0.5) * 2.0
    albedo = base[None, :] * brightness[:, None]
    if dirt > 0:
        d = fbm(p, 0.6, seed + 7)
        stain = np.clip((d - 0.55) * 4.0, 0, 1) * dirt
        albedo = albedo * (1.0 - 0.6 * stain[:, None]) + 0.08 * stain[:, None]
    return np.clip(albedo, 0.0, 1.0)
