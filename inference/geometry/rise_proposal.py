"""Where depth shows steps going up: a region of interest for an ascending flight, from depth alone.

The RGB detector misses flights (the default one gives no box on 12 of the 55 ascending frames
of the localization benchmark, seed 9001, most of them seen level from 3-5 m). Depth shows an
ascending flight plainly: going up an image column from the robot's feet, the rays meet the
floor, then level treads, each one rise higher than the last and one run farther. Where enough
neighbouring columns show two or more such treads above the floor, with one rise between them,
their pixels are the region; the geometry stage then verifies it like any other region
(nosings with a consistent step model), and :func:`confirms` keeps only an ascending flight of
that rise.

One level tread is not a step: a bench, a kerb, a table and a single step show one. Shelves
stack level surfaces too, but at one distance: each tread here must lie farther than the one
below it.

Pixels (u, v); points in the camera frame (OpenCV optical), metres; heights along gravity, up,
relative to the floor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stairloc.inference.common.dataclass_config import NON_NEGATIVE, POSITIVE, limits
from stairloc.inference.geometry.brink import _floor_of, _grid_heights
from stairloc.inference.geometry.camera import Intrinsics, project
from stairloc.inference.geometry.gravity import GroundFrame


@dataclass(frozen=True)
class RiseProposalConfig:
    """Ascending flights from depth (pipeline ``rise``): proposals where the detector and the
    brink proposal find nothing."""

    _limits = POSITIVE   # numeric fields without limits of their own

    enabled: bool = True
    column_step_px: int = 4          # every column_step_px-th column (every row is read)
    row_gap_px: int = 2              # a sample is level against the one this many rows above
    #: Level: the height changes by at most this share of the distance moved on the ground.
    level_slope: float = 0.3
    min_tread_samples: int = 2       # level samples in a row that make a tread ...
    #: ... and at least this share of the rows the shortest run spans at its height and
    #: distance (a noisy vertical face shows a level pair of samples now and then).
    min_tread_share: float = field(default=0.25, metadata=limits(NON_NEGATIVE))
    #: Two treads whose heights differ by less than this are one (noise split it), metres.
    same_level_m: float = 0.04
    #: Rises between treads must agree within this (metres).
    rise_tolerance_m: float = 0.035
    min_treads: int = 2              # treads above the floor a column must show
    #: Between two treads, at least this share of the rows their riser spans (a ramp's level
    #: runs have hardly a row between them).
    min_riser_share: float = field(default=0.3, metadata=limits(NON_NEGATIVE))
    min_columns: int = 5             # neighbouring columns that show the same steps
    #: Columns that show steps of one rise are neighbours across this many sampled columns
    #: that do not (far away, noise hides the treads of some columns).
    max_column_gap: int = 8
    #: ... and whose first treads lie this close (metres along the ray on the ground).
    same_distance_m: float = 0.6
    #: The region reaches this share of the treads' height in the image above the highest.
    above_share: float = field(default=0.5, metadata=limits(NON_NEGATIVE))
    max_distance_m: float = 6.0      # treads farther than this are not looked at
    margin_px: int = 20              # added around the treads' pixels
    #: An estimate found in the region is that flight when it goes up and its rise is the
    #: proposal's within this (metres).
    confirm_rise_m: float = field(default=0.04, metadata=limits(NON_NEGATIVE))


@dataclass(frozen=True)
class RiseProposal:
    """Treads going up in depth: the region around them (pixels), the rise between them
    (metres), how many columns show them, and the floor height (metres, up, relative to the
    camera)."""

    roi: tuple[int, int, int, int]
    rise_m: float
    columns: int
    floor_height_m: float

    def as_dict(self) -> dict:
        return {"source": "depth-rise", "box_xyxy": [float(v) for v in self.roi],
                "rise_m": self.rise_m, "columns": self.columns,
                "floor_height_m": self.floor_height_m}


@dataclass(frozen=True)
class _Tread:
    height: float     # metres above the floor
    distance: float   # metres, on the ground, from the camera
    top: int          # image rows it spans
    bottom: int


def _treads(height: np.ndarray, dist: np.ndarray, level: np.ndarray, rows: np.ndarray,
            cfg: RiseProposalConfig, camera_height_m: float, fy: float, run_min_m: float
            ) -> list[list[_Tread]]:
    """Per column of the (rows, columns) grids: its runs of level samples, bottom first, as
    treads (mean height and distance); a run closer in height than ``same_level_m`` to the
    one below it joins it (noise split them; the lowest run's height, the farthest distance).

    A run counts with at least ``min_tread_samples`` samples, and at least ``min_tread_share``
    of the rows a tread ``run_min_m`` deep spans at its height and distance (``fy`` pixels of
    focal length, the camera ``camera_height_m`` above the floor): a noisy vertical face
    shows a level pair of samples now and then, a tread a row for every few centimetres."""
    n_rows, n_cols = level.shape
    lv = level.T
    padded = np.zeros((n_cols, n_rows + 2), dtype=np.int8)
    padded[:, 1:-1] = lv
    change = np.diff(padded, axis=1)
    col_s, start = np.nonzero(change == 1)
    _, end = np.nonzero(change == -1)                   # exclusive; same order as the starts
    sums = []
    for values in (height.T, dist.T):
        c = np.zeros((n_cols, n_rows + 1))
        np.cumsum(np.where(lv, values, 0.0), axis=1, out=c[:, 1:])
        sums.append((c[col_s, end] - c[col_s, start]) / (end - start))
    below_camera = np.maximum(camera_height_m - sums[0], 0.0)
    # The angle a tread run_min_m deep subtends seen from that height and distance, in rows.
    rows_of_tread = fy * below_camera * run_min_m / np.maximum(sums[1] ** 2
                                                               + below_camera**2, 1e-6)
    long = (end - start) >= np.maximum(cfg.min_tread_samples,
                                       cfg.min_tread_share * rows_of_tread)
    col_s, start, end = col_s[long], start[long], end[long]
    sums = [v[long] for v in sums]
    per_col: list[list[_Tread]] = [[] for _ in range(n_cols)]
    if not len(col_s):
        return per_col
    order = np.lexsort((-start, col_s))                 # by column, bottom-most run first
    col_s, start, end = col_s[order], start[order], end[order]
    h, d = sums[0][order], sums[1][order]
    # A run joins the one below it in its column when their heights are that close.
    new = np.ones(len(order), dtype=bool)
    new[1:] = (col_s[1:] != col_s[:-1]) | (np.abs(np.diff(h)) >= cfg.same_level_m)
    first = np.flatnonzero(new)
    last = np.append(first[1:], len(order)) - 1
    far = np.maximum.reduceat(d, first)
    for f, la, dist_max in zip(first.tolist(), last.tolist(), far.tolist(), strict=True):
        per_col[col_s[f]].append(_Tread(float(h[f]), dist_max, int(rows[start[la]]),
                                        int(rows[end[f] - 1])))
    return per_col


def _one_run(farther: float, run_range: tuple[float, float]) -> bool:
    """Whether a tread ``farther`` metres beyond the last (along the camera's ray, on the
    ground) can be the next step: a run or more, at most twice the longest (a run seen at up
    to 60 degrees off the ray). Anything farther is something else behind an object in front."""
    return run_range[0] <= farther <= 2.0 * run_range[1]


def _riser_between(lower: _Tread, upper: _Tread, rise: float, fy: float,
                   cfg: RiseProposalConfig) -> bool:
    """Whether the rows between two treads can hold the riser between them: at least
    ``min_riser_share`` of the rows a vertical face ``rise`` metres high spans at the upper's
    distance (``fy``: focal length, pixels). Noise breaks a ramp's surface into level runs
    with hardly a row between them."""
    return lower.top - upper.bottom >= cfg.min_riser_share * fy * rise / max(upper.distance,
                                                                             1e-6)


def _steps_of(treads: list[_Tread], rise_range: tuple[float, float],
              run_range: tuple[float, float], cfg: RiseProposalConfig, fy: float = 0.0
              ) -> tuple[float, list[_Tread]] | None:
    """The most treads, bottom up, that lie one rise apart (within ``rise_range``, each where
    the rise so far predicts it within ``rise_tolerance_m``) and each farther than the last
    by one run (:func:`_one_run`), with room for a riser between them
    (:func:`_riser_between`): (the rise, its treads above the floor), or None with fewer than
    ``min_treads`` or where the lowest does not stand a whole number of rises above the
    floor. Treads between them that fit no step (a few level samples on a noisy riser)
    are passed over."""
    best: tuple[float, list[_Tread]] | None = None
    for i, first in enumerate(treads):
        for j in range(i + 1, len(treads)):
            rise = treads[j].height - first.height
            if rise > rise_range[1]:
                break
            if rise < rise_range[0] or not _one_run(treads[j].distance - first.distance,
                                                    run_range):
                continue
            if not _riser_between(first, treads[j], rise, fy, cfg):
                continue
            chain = [first, treads[j]]
            for t in treads[j + 1:]:
                expected = chain[-1].height + rise
                if t.height > expected + cfg.rise_tolerance_m:
                    break
                if (abs(t.height - expected) <= cfg.rise_tolerance_m
                        and _one_run(t.distance - chain[-1].distance, run_range)
                        and _riser_between(chain[-1], t, rise, fy, cfg)):
                    chain.append(t)
                    rise = (chain[-1].height - chain[0].height) / (len(chain) - 1)
            above = [c for c in chain if c.height > cfg.same_level_m]
            # A flight's treads stand a whole number of rises above the floor (the lowest
            # seen may not be the first: something in front hides the others).
            steps = above[0].height / rise if above else 0.0
            whole = round(steps) >= 1 and abs(steps - round(steps)) * rise <= cfg.rise_tolerance_m
            if (len(above) >= cfg.min_treads and whole
                    and (best is None or len(above) > len(best[1]))):
                best = (rise, above)
    return best


def propose_rise_roi(depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                     cfg: RiseProposalConfig = RiseProposalConfig(),
                     rise_range_m: tuple[float, float] = (0.08, 0.25),
                     run_range_m: tuple[float, float] = (0.18, 0.45),
                     floor_tolerance_m: float = 0.04, min_range_m: float = 0.1,
                     max_range_m: float = 10.0) -> RiseProposal | None:
    """The region where neighbouring image columns show treads going up from the floor, or
    None.

    ``depth``: (H, W) z-depth in metres aligned with the image; holes 0 or NaN. ``frame``:
    gravity and, where known, the camera height (it fixes the floor; without it the commonest
    height of the lower half of the image). ``rise_range_m`` and ``run_range_m``: the
    geometry's step model (metres); a tread's distance is along the camera's ray on the
    ground, so a run seen at an angle only counts as longer.
    """
    h_img, w_img = depth.shape
    rows = np.arange(h_img)
    cols = np.arange(cfg.column_step_px // 2, w_img, max(1, cfg.column_step_px))
    g = _grid_heights(depth, rows, cols, intr, frame, min_range_m, max_range_m)
    floor = _floor_of(g, rows, frame, h_img / 2, floor_tolerance_m)
    if floor is None:
        return None
    height = g.height - floor                       # above the floor
    # Distance on the ground: the ray's horizontal length per unit of z, times z.
    horizontal = np.sqrt(np.maximum(g.ray_len**2 - g.down**2, 0.0))
    dist = horizontal * np.where(g.valid, g.z, np.nan)
    k = max(1, cfg.row_gap_px)
    level = np.zeros_like(g.valid)
    dh = height[:-k] - height[k:]                  # a row's sample against the one k below
    dd = dist[:-k] - dist[k:]
    with np.errstate(invalid="ignore"):
        level[:-k] = (dd > 0) & (np.abs(dh) <= cfg.level_slope * dd)
        level &= dist <= cfg.max_distance_m
    found: list[tuple[int, float, list[_Tread]]] = []
    for c, treads in enumerate(_treads(height, dist, level, rows, cfg, -floor, intr.fy,
                                       run_range_m[0])):
        steps = _steps_of(treads, rise_range_m, run_range_m, cfg, intr.fy)
        if steps is not None:
            found.append((c, *steps))
    if len(found) < cfg.min_columns:
        return None
    # The columns that agree on the commonest rise, in the widest group of neighbours whose
    # first treads lie at one distance; with the groups of the same rise and distance beside
    # it (something standing in front of the flight splits its columns).
    rises = np.array([f[1] for f in found])
    agree = [f for f, r in zip(found, rises, strict=True)
             if abs(r - np.median(rises)) <= cfg.rise_tolerance_m]
    groups: list[list[tuple[int, float, list[_Tread]]]] = []
    for f in agree:
        if (groups and f[0] - groups[-1][-1][0] <= cfg.max_column_gap
                and abs(f[2][0].distance - groups[-1][-1][2][0].distance)
                <= cfg.same_distance_m):
            groups[-1].append(f)
        else:
            groups.append([f])
    if not groups:
        return None
    main = max(groups, key=len)
    if len(main) < cfg.min_columns:
        return None

    def where(g: list[tuple[int, float, list[_Tread]]]) -> tuple[float, float]:
        return (float(np.median([f[1] for f in g])),
                float(np.median([f[2][0].distance for f in g])))

    rise, distance = where(main)
    group = sorted((f for g in groups
                    if g is main or (abs(where(g)[0] - rise) <= cfg.rise_tolerance_m
                                     and abs(where(g)[1] - distance) <= cfg.same_distance_m)
                    for f in g), key=lambda f: f[0])
    u0, u1 = cols[group[0][0]], cols[group[-1][0]]
    v0 = min(t.top for f in group for t in f[2])
    v1 = max(t.bottom for f in group for t in f[2])
    # The flight goes on above its highest tread seen (those above the camera show only their
    # risers): the region reaches as far again above it.
    v0 -= cfg.above_share * (v1 - v0)
    m = cfg.margin_px
    roi = (int(max(0, u0 - m)), int(max(0, v0 - m)), int(min(w_img, u1 + m + 1)),
           int(min(h_img, v1 + 2 * m + 1)))
    return RiseProposal(roi, rise, len(group), floor)


def confirms(proposal: RiseProposal, direction: str, rise_m: float | None,
             first_step_cam: np.ndarray, intr: Intrinsics, cfg: RiseProposalConfig) -> bool:
    """Whether an estimate found in a proposal's region is that flight: it goes up, its rise
    is the proposal's within ``cfg.confirm_rise_m``, and its first step (camera frame, metres)
    projects into the region's columns, between its top and as far again below its bottom
    (steps hidden behind something in front put the first step below the treads seen)."""
    if direction != "up" or rise_m is None:
        return False
    if abs(rise_m - proposal.rise_m) > cfg.confirm_rise_m:
        return False
    px = project(np.asarray(first_step_cam, dtype=np.float64).reshape(1, 3), intr)[0]
    x0, y0, x1, y1 = proposal.roi
    return bool(np.all(np.isfinite(px)) and x0 <= px[0] <= x1
                and y0 <= px[1] <= y1 + (y1 - y0))
