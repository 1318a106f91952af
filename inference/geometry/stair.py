"""Stair pose, direction and step geometry from parallel image segments and an aligned depth image.

The paper's localization module, made robust: each segment's pixels get a depth (holes and flying
pixels rejected), are unprojected to the camera frame and fitted with a 3D line; lines that are not
horizontal are dropped; the rest are projected onto the ground, fitted by total least squares and
filtered by RANSAC on their ground angle. The stair angle is the circular mean of those axial
directions. Lines at the same distance along the run are one nosing (its highest line: the
others are riser bottoms). A regular step model over the nosings gives rise, run and the count
of steps, and a stair is only reported when that model is consistent (or when a descending
flight's brink has a measured drop behind it).

All points are in the camera frame (OpenCV optical: x right, y down, z forward), metres; the
ground frame is :class:`~stairloc.inference.geometry.gravity.GroundFrame`. Angles are radians
inside, degrees in :class:`StairEstimate`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from stairloc.inference.common.dataclass_config import FRACTION, NON_NEGATIVE, POSITIVE, limits
from stairloc.inference.geometry.brink_edge import BrinkEdge
from stairloc.inference.geometry.camera import Intrinsics, project, unproject
from stairloc.inference.geometry.depth import (
    DepthSamplingConfig,
    ragged_median,
    sample_behind,
    sample_segments_depth,
)
from stairloc.inference.geometry.edges import edge_profile, edge_support
from stairloc.inference.geometry.fitting import (
    LineFit,
    axial_mean,
    fit_lines,
    fit_lines_robust,
    ransac_axial,
    wrap_axial,
)
from stairloc.inference.geometry.floor import FloorEstimate, floor_in_front
from stairloc.inference.geometry.gravity import GroundFrame, matrix_to_quaternion
from stairloc.inference.geometry.see_through import nosing_span, see_through_share
from stairloc.inference.geometry.steps import StepModel, fit_step_model


@dataclass(frozen=True)
class StairGeometryConfig:
    """Thresholds of the stair geometry. Metres, pixels and degrees as named."""

    _limits = POSITIVE   # numeric fields without limits of their own

    min_points_per_segment: int = 8
    min_depth_fraction: float = field(default=0.3, metadata=limits(NON_NEGATIVE))
    line_outlier_m: float = 0.03
    line_outlier_rel: float = 0.01
    max_tilt_deg: float = 12.0
    ground_angle_tolerance_deg: float = 6.0
    same_nosing_distance_m: float = 0.08
    same_nosing_height_m: float = 0.06
    min_nosings: int = 3
    rise_range_m: tuple[float, float] = (0.08, 0.25)
    run_range_m: tuple[float, float] = (0.18, 0.45)
    step_tolerance_m: float = 0.05
    step_tolerance_rel: float = 0.015
    direction_epsilon_m: float = 0.05
    brink_drop_min_m: float = 0.10
    brink_band_px: tuple[int, int] = (4, 24)
    brink_min_fraction: float = field(default=0.25, metadata=limits(NON_NEGATIVE))
    #: A brink alone (no step model) is reported only with a yaw this certain (1 sigma, deg):
    #: one short edge far away is as likely the side of an opening or the end of the depth.
    brink_max_yaw_std_deg: float = 2.0
    #: With a camera height, a nosing of an ascending flight lower than this share of its rise
    #: above the floor lies on the floor (0: not checked) and is left out of the flight.
    ascending_floor_fraction: float = field(default=0.5, metadata=limits(NON_NEGATIVE))
    #: With a camera height, an ascending flight whose first nosing seen stands a whole number
    #: of rises above the floor, within this share of a rise, has that many steps minus one
    #: hidden below it (behind a crate or a bush in front of the flight): the first step is
    #: reported where the step model puts the lowest, up to ``max_hidden_steps`` (0: never).
    hidden_step_tolerance: float = field(default=0.25, metadata=limits(FRACTION))
    max_hidden_steps: int = field(default=3, metadata=limits(NON_NEGATIVE))
    #: With no camera height given, an ascending flight's floor is looked for in depth in front
    #: of it (:mod:`~stairloc.inference.geometry.floor`) and stands in for the floor under the
    #: camera: the floor edge rule, the steps looked for back down to it and the steps hidden
    #: below the first nosing seen then work as with a height (False: not looked for).
    floor_from_depth: bool = True
    #: Pixel uncertainty of a segment end, for the errors of widths and midpoints.
    endpoint_sigma_px: float = 1.5
    #: How far (metres) a nosing may be grown past its detected ends where depth still shows it.
    max_extension_m: float = field(default=1.0, metadata=limits(NON_NEGATIVE))
    #: Unsupported pixels in a row that end the growth of a nosing.
    extension_max_gap_px: int = 8
    #: A pixel past a nosing's detected ends supports it only where the depth step across it
    #: (tread beyond, riser or floor before) keeps the sign and at least this share of the size
    #: it has along the detected part: past a flight's end, a side wall seen at a grazing
    #: angle or a box beside the flight has a surface at the line's depth but no such step
    #: (0: not checked).
    extension_min_step_share: float = field(default=0.5, metadata=limits(FRACTION))
    #: A step flight's nosings grow on behind what stands in front of them (every depth
    #: across the line nearer) and join the edge beyond (see :func:`_extend_by_depth`).
    extension_behind_occluders: bool = True
    #: Beyond a brink, no depth within range counts as "lower than the ray at maximum range".
    brink_unseen_is_drop: bool = True
    #: Nosings the step model predicts past the last detected one that are looked for in depth.
    complete_max_steps: int = field(default=20, metadata=limits(NON_NEGATIVE))
    #: Share of a predicted nosing's samples that must show an edge for it to be added.
    complete_min_support: float = 0.5
    #: Consecutive nosings of a flight share at least this much of the shorter one's extent
    #: along the nosings (0: not checked).
    min_nosing_overlap: float = field(default=0.3, metadata=limits(NON_NEGATIVE))
    #: A flight is refused when more than this share of the depth between its nosings lies
    #: beyond them along the run (a shelf's back, the space under a bench: see
    #: :mod:`~stairloc.inference.geometry.see_through`); 1: not checked ...
    max_see_through: float = field(default=0.1, metadata=limits(FRACTION))
    #: ... where "beyond" is farther than the pair's farther nosing by this (metres; a nosing's
    #: overhang is 2-4 cm) plus three times the depth noise ...
    see_through_tolerance_m: float = 0.08
    #: ... and only with at least this many depth samples between the nosings.
    see_through_min_samples: int = 20
    #: Seeing beyond an ascending pair through the opening between them (a ray that crosses the
    #: farther nosing's riser plane between the two nosings' heights) is an open riser, not a
    #: shelf's back: not counted.
    see_through_riser_gaps: bool = True


@dataclass
class Nosing:
    """One stair nosing: the merged 3D points of the image segments that lie on it, its 3D line
    and where it lies along the flight."""

    points: np.ndarray              # (n, 3) camera frame, metres
    segment_ids: list[int]          # the input segments on it (none for one found in depth)
    line: LineFit                   # 3D TLS line through the points, camera frame, metres
    s: float                        # mean distance along the run axis (ground frame), metres
    h: float                        # mean height relative to the camera (up), metres
    s_se: float                     # 1-sigma errors of s and h, metres
    h_se: float

    @staticmethod
    def from_points(points: np.ndarray, segment_ids: list[int], line: LineFit,
                    frame: GroundFrame, run_axis_g: np.ndarray) -> Nosing:
        """The nosing of ``points`` (camera frame, metres) on ``line``: s and h are their mean
        run distance and height on ``frame``'s ground; their errors the residual spread about
        the line over the square root of the count."""
        g = frame.to_ground(points)
        sigma = max(line.rms, 1e-4) / math.sqrt(len(points))
        return Nosing(points, segment_ids, line, float(np.mean(g @ run_axis_g)),
                      -float(np.mean(g[:, 1])), sigma, sigma)


@dataclass
class StairEstimate:
    """A localized staircase. Points in the camera frame (OpenCV optical: x right, y down,
    z forward), metres; angles in degrees; ``std`` holds the 1-sigma errors of the fields of
    the same names (and ``gravity_deg`` is added by the pipeline)."""

    #: The paper's position: the mean of the nosings' points, one per image pixel along each.
    position_m: list[float]
    #: The nosing nearest the robot (downstairs: the brink), at the middle of the flight's width.
    first_step_m: list[float]
    #: The nosings' direction on the ground, from the camera's x axis towards its z axis,
    #: in (-90, 90].
    yaw_deg: float
    #: camera_R_stair as a quaternion (x, y, z, w); the same rotation as ``rotation``.
    quaternion_xyzw: list[float]
    #: "up", "down" or "ambiguous".
    direction: str
    #: The first nosing's height above the floor under the camera, m; with no camera height
    #: given, above the floor seen in depth in front of an ascending flight
    #: (:mod:`~stairloc.inference.geometry.floor`), else None.
    height_m: float | None
    #: The step model's rise and run (None for a lone brink), metres.
    rise_m: float | None
    run_m: float | None
    #: The widest nosing's extent along the nosings' direction on the ground, metres.
    width_m: float
    #: Steps from the first nosing to the last one found (1 for a lone brink).
    n_steps: int
    std: dict[str, float | list[float] | None]
    #: The direction from the first step's height, and from the trend of the nosings' heights.
    direction_from_height: str | None = None
    direction_from_trend: str | None = None
    #: "steps" (a consistent step model) or "brink" (a descending flight's edge with a drop).
    kind: str = "steps"
    #: Steps of an ascending flight hidden below the first nosing seen (a whole number of rises
    #: above the floor, see :func:`_hidden_steps`); ``first_step_m`` and ``height_m`` are then
    #: the step model's lowest step, ``n_steps`` counts them.
    hidden_steps: int = 0
    #: camera_R_stair, the rows of a 3 x 3 rotation whose columns are the stair frame's axes in
    #: the camera frame: x along the nosings (towards larger camera x), y along gravity (down),
    #: z = x cross y (up the run, away from the camera, level).
    rotation: list[list[float]] = field(default_factory=lambda: np.eye(3).tolist())

    @property
    def nosing_direction(self) -> np.ndarray:
        """Unit direction of the nosings (camera frame): the stair frame's x axis."""
        return np.asarray(self.rotation, dtype=np.float64)[:, 0]

    @property
    def run_direction(self) -> np.ndarray:
        """Unit, level direction up the run, away from the camera (camera frame): its z axis."""
        return np.asarray(self.rotation, dtype=np.float64)[:, 2]


@dataclass
class GeometryResult:
    """The estimate, or None with the reason; plus which input segments ended up as nosings."""

    estimate: StairEstimate | None
    reason: str | None
    kept_segments: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    #: How many segments survived each stage (for debugging a frame).
    counts: dict[str, int] = field(default_factory=dict)


def _no_stair(reason: str, counts: dict[str, int] | None = None) -> GeometryResult:
    return GeometryResult(None, reason, counts=dict(counts or {}))


@dataclass
class _SegmentLine:
    seg_id: int
    points: np.ndarray   # camera frame
    line: LineFit        # camera frame
    ground_angle: float  # radians, axial, ground frame


#: One frame's 3D lines of the segments already measured (key: the segment's bytes), or why a
#: segment gave none: the depth-edge fallback and the second parallel hypothesis meet the same
#: segments again. Valid for one depth image, frame and config only.
SegmentLineMemo = dict[bytes, "_SegmentLine | str"]


def _segment_lines(segments: np.ndarray, depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                   cfg: StairGeometryConfig, depth_cfg: DepthSamplingConfig,
                   memo: SegmentLineMemo | None = None
                   ) -> tuple[list[_SegmentLine], dict[str, int]]:
    """3D line per segment; drops those with too little depth or that are not horizontal.

    A segment's line does not depend on the other segments (each is sampled and fitted on its
    own, in one batch), so those in ``memo`` are taken from it and the new ones added to it.
    """
    memo = {} if memo is None else memo
    keys = [seg.tobytes() for seg in segments]
    todo = [k for k, key in enumerate(keys) if key not in memo]
    if todo:
        for k, outcome in zip(todo, _measure_lines(segments[todo], depth, intr, frame, cfg,
                                                   depth_cfg), strict=True):
            memo[keys[k]] = outcome
    lines, dropped = [], {"depth": 0, "not_straight": 0, "not_horizontal": 0}
    for k, key in enumerate(keys):
        outcome = memo[key]
        if isinstance(outcome, str):
            dropped[outcome] += 1
        else:
            lines.append(dataclasses.replace(outcome, seg_id=k))
    return lines, dropped


def _measure_lines(segments: np.ndarray, depth: np.ndarray, intr: Intrinsics,
                   frame: GroundFrame, cfg: StairGeometryConfig,
                   depth_cfg: DepthSamplingConfig) -> list[_SegmentLine | str]:
    """Per segment, its 3D line (``seg_id``: its index here), or why it has none: "depth",
    "not_straight" or "not_horizontal"."""
    outcome: list[_SegmentLine | str] = ["depth"] * len(segments)
    max_tilt = math.sin(math.radians(cfg.max_tilt_deg))
    samples = sample_segments_depth(depth, segments, depth_cfg, with_floor=True)
    n_samples = np.maximum(2, np.ceil(np.hypot(segments[:, 2] - segments[:, 0],
                                               segments[:, 3] - segments[:, 1]))) + 1
    n_depth = np.array([len(d) for _, d, _ in samples])
    enough = n_depth >= np.maximum(cfg.min_points_per_segment,
                                   cfg.min_depth_fraction * n_samples)
    ids = np.flatnonzero(enough).tolist()
    if not ids:
        return outcome
    # All segments' samples unprojected at once, then split again per segment.
    cuts = np.cumsum(n_depth[ids])[:-1]
    point_sets = np.split(unproject(np.concatenate([samples[k][0] for k in ids]),
                                    np.concatenate([samples[k][1] for k in ids]), intr), cuts)
    thresholds = _line_tolerance(ragged_median([samples[k][1] for k in ids]), cfg, depth_cfg)
    straight = []
    for k, pts, (fit, inl) in zip(ids, point_sets, fit_lines_robust(point_sets, thresholds),
                                  strict=True):
        fit = _with_rms_floor(fit, samples[k][2])
        if inl.sum() < max(cfg.min_points_per_segment, 0.5 * len(pts)):
            outcome[k] = "not_straight"
        elif abs(float(fit.direction @ frame.gravity)) > max_tilt:
            outcome[k] = "not_horizontal"
        else:
            straight.append((k, pts[inl], fit))
    if not straight:
        return outcome
    ground = frame.to_ground(np.concatenate([pts for _, pts, _ in straight]))[:, [0, 2]]
    grounds = fit_lines(np.split(ground, np.cumsum([len(pts) for _, pts, _ in straight])[:-1]))
    for (k, pts, fit), g in zip(straight, grounds, strict=True):
        angle = wrap_axial(math.atan2(g.direction[1], g.direction[0]))
        outcome[k] = _SegmentLine(k, pts, fit, angle)
    return outcome


def _nosings(lines: list[_SegmentLine], segments: np.ndarray, intr: Intrinsics,
             frame: GroundFrame, run_axis_g: np.ndarray, cfg: StairGeometryConfig
             ) -> list[Nosing]:
    """Group lines by distance along the run; the highest line(s) of a group are its nosing,
    its extent no longer than its segments show (:func:`_clipped_to_segments`)."""
    counts = np.array([len(ln.points) for ln in lines])
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    g_all = frame.to_ground(np.concatenate([ln.points for ln in lines]))
    s = np.add.reduceat(g_all @ run_axis_g, starts) / counts
    h = -np.add.reduceat(g_all[:, 1], starts) / counts
    order = np.argsort(s)
    groups: list[list[int]] = []
    for i in order.tolist():
        if groups and s[i] - s[groups[-1][-1]] <= cfg.same_nosing_distance_m:
            groups[-1].append(i)
        else:
            groups.append([i])
    members_of = []
    for grp in groups:
        top = max(h[i] for i in grp)
        members_of.append([i for i in grp if h[i] >= top - cfg.same_nosing_height_m])
    point_sets = [np.concatenate([lines[i].points for i in members]) for members in members_of]
    nosings = [Nosing.from_points(pts, [lines[i].seg_id for i in members],
                                  _clipped_to_segments(_with_rms_floor(fit, _members_rms(
                                      [lines[i].line for i in members])),
                                      segments[[lines[i].seg_id for i in members]], intr),
                                  frame, run_axis_g)
               for members, pts, fit in zip(members_of, point_sets, fit_lines(point_sets),
                                            strict=True)]
    return nosings


def _members_rms(fits: list[LineFit]) -> float:
    """The residual (metres) of the lines ``fits`` taken together, each with its own residual
    (which holds the floor of a line whose depth came from a surface, :func:`_with_rms_floor`):
    the root of their point-weighted mean square. A nosing refitted to its segments' points
    keeps at least that."""
    n = np.array([f.n for f in fits], dtype=np.float64)
    rms = np.array([f.rms for f in fits])
    return float(np.sqrt(np.sum(n * rms**2) / max(float(n.sum()), 1.0)))


def _clipped_to_segments(line: LineFit, segments: np.ndarray, intr: Intrinsics) -> LineFit:
    """``line`` (camera frame) with its extent cut to where its image segments (K, 4) end.

    A fitted line's extent is the extreme of its points' positions along it; where the line
    runs away from the camera, each point's depth noise moves it along the line, and the
    extremes of noisy positions lie beyond the true ends (a far nosing at 30 deg of yaw read
    3 px longer than its segment). The segments' end pixels, seen on the line, do not move.
    """
    ends_px = segments.reshape(-1, 2).astype(np.float64)
    t = _along_line_at_rays(line.centroid, line.direction,
                            unproject(ends_px, np.ones(len(ends_px)), intr))
    lo, hi = max(line.extent[0], float(t.min())), min(line.extent[1], float(t.max()))
    if not lo < hi or (lo, hi) == tuple(line.extent):
        return line
    return LineFit(line.centroid, line.direction, (lo, hi), line.rms, line.n)


def _along_line_at_rays(centroid: np.ndarray, direction: np.ndarray,
                        rays: np.ndarray) -> np.ndarray:
    """For viewing rays (N, 3) from the camera centre (camera frame), the position (metres
    from ``centroid``) of the point of the 3D line ``centroid + t direction`` nearest each
    ray: where the line is seen at those pixels. A ray along the line gives its foot."""
    rays = rays / np.maximum(np.linalg.norm(rays, axis=1, keepdims=True), 1e-12)
    b = rays @ direction
    w_d = float(centroid @ direction)
    denom = 1.0 - b * b
    on_ray = b * (rays @ centroid) - w_d          # minimises |c + t d - s r| over t and s
    return np.where(denom > 1e-6, on_ray / np.maximum(denom, 1e-6), -w_d)


def _line_tolerance(z: np.ndarray, cfg: StairGeometryConfig,
                    depth_cfg: DepthSamplingConfig) -> np.ndarray:
    """How far (metres) a depth sample may lie from a nosing line at depth z and still count."""
    z = np.asarray(z, dtype=np.float64)
    return np.maximum(np.maximum(cfg.line_outlier_m, cfg.line_outlier_rel * z),
                      3 * depth_cfg.sigma(z))


def _extend_by_depth(nosings: list[Nosing], depth: np.ndarray, intr: Intrinsics,
                     cfg: StairGeometryConfig, depth_cfg: DepthSamplingConfig,
                     same_step: bool = True, behind_occluders: bool = False) -> list[Nosing]:
    """Grow each nosing's 3D extent along its line while the depth image still shows its edge.

    Line detectors often stop short of an edge's ends where contrast fades; the depth does not.
    From each end, step along the 3D line by one pixel's worth; ``extension_max_gap_px`` steps
    in a row without :func:`~stairloc.inference.geometry.edges.edge_support` end the growth
    (a gap that short, say behind a railing post, is bridged). With ``behind_occluders`` (a
    step flight's nosings) and ``extension_behind_occluders``, steps where something stands in
    front of the line (a box, a pillar: every depth across it nearer) are no gap: the growth
    goes on behind it and takes up the edge where it shows again with the same depth step
    (:func:`_seen_again`), but ends where it was last seen if it does not (a flight whose end
    a box hides is not made wider than it is seen). A brink's drop is not held to one size,
    so nothing would tell its edge beyond a box from the box's own foot: a brink is not grown
    behind occluders. ``same_step`` (a step flight's
    nosings): a step supports the growth only where the depth step across the line also keeps
    what it is along the detected part (``extension_min_step_share``); a brink's drop varies
    with what lies beyond it, and is not held to it. Every nosing's steps on both sides are
    judged in one call (a call costs about half a millisecond however many points), its first
    steps first.
    """
    sides = []                                    # (nosing index, side, t (all steps))
    for i, nosing in enumerate(nosings):
        line = nosing.line
        step = max(float(line.midpoint[2]) / intr.fx, 1e-3)   # metres per pixel at the nosing
        max_steps = int(cfg.max_extension_m / step)
        for side, sign in ((1, 1.0), (0, -1.0)):
            if max_steps > 0:
                sides.append((i, side, sign * np.arange(1, max_steps + 1) * step
                              + line.extent[side]))
    ends = [list(n.line.extent) for n in nosings]
    gap = cfg.extension_max_gap_px
    check_step = same_step and cfg.extension_min_step_share > 0
    steps_ref = [0.0] * len(nosings)
    # Growth mostly stops within a few pixels: every side's first steps are judged together,
    # and only the sides still growing at the end of them are judged over their whole length.
    # (Whether a step ends the growth depends only on the steps before it.) The first call
    # also samples the detected parts, for the depth step they keep.
    pending = [(i, side, t[:4 * gap]) for i, side, t in sides]
    full = {(i, side): t for i, side, t in sides}
    while pending:
        pts = np.concatenate([nosings[i].line.centroid + t[:, None] * nosings[i].line.direction
                              for i, _, t in pending])
        dirs = np.concatenate([np.broadcast_to(nosings[i].line.direction, (len(t), 3))
                               for i, _, t in pending])
        n_ext = len(pts)
        if check_step:
            ref_pts, ref_dirs = _detected_samples(nosings)
            pts, dirs = np.concatenate([pts, ref_pts]), np.concatenate([dirs, ref_dirs])
        supported_all, step_all, hidden_all = edge_profile(
            pts, dirs, depth, intr, _line_tolerance(pts[:, 2], cfg, depth_cfg), depth_cfg)
        if not (cfg.extension_behind_occluders and behind_occluders):
            hidden_all = np.zeros_like(supported_all)
        if check_step:
            steps_ref = _depth_steps_along(nosings, pts[n_ext:], supported_all[n_ext:],
                                           step_all[n_ext:], depth_cfg)
            check_step = False
        bounds = np.cumsum([0] + [len(t) for _, _, t in pending])
        still = []
        for (i, side, t), lo, hi in zip(pending, bounds[:-1], bounds[1:], strict=True):
            supported = supported_all[lo:hi]
            if steps_ref[i] != 0.0:
                with np.errstate(invalid="ignore"):
                    supported = supported & (step_all[lo:hi] / pts[lo:hi, 2] ** 2
                                             * np.sign(steps_ref[i])
                                             >= cfg.extension_min_step_share * abs(steps_ref[i]))
            misses = np.convolve(~supported & ~hidden_all[lo:hi], np.ones(gap, dtype=int),
                                 mode="full")[:len(t)]
            stop = np.flatnonzero(misses >= gap)
            if not len(stop) and len(t) < len(full[i, side]):
                still.append((i, side, full[i, side]))
                continue
            n_ok = (stop[0] - gap + 1) if len(stop) else len(supported)
            good = np.flatnonzero(supported[:max(n_ok, 0)])
            good = _seen_again(good, np.flatnonzero(hidden_all[lo:hi][:max(n_ok, 0)]), gap,
                               depth_cfg.window_px)
            if len(good):
                ends[i][side] = float(t[good[-1]])
        pending = still
    out = []
    for nosing, (e0, e1) in zip(nosings, ends, strict=True):
        line = nosing.line
        if [e0, e1] == list(line.extent):
            out.append(nosing)
            continue
        grown = LineFit(line.centroid, line.direction, (e0, e1), line.rms, line.n)
        out.append(dataclasses.replace(nosing, line=grown))
    return out


def _seen_again(good: np.ndarray, hidden: np.ndarray, gap: int, margin: int) -> np.ndarray:
    """The growth steps (indices, ascending) that support a nosing, of those in ``good``,
    once growth has gone on behind something in front of it (at the steps ``hidden``): past
    the first hidden step, a step within ``margin`` steps of a hidden one does not count (the
    occluder's own outline and foot are edges near the line's depth), and the others only
    where at least ``gap`` of them show the edge again (a single step seen past a side wall
    the line ran into is no nosing)."""
    if not len(hidden) or not len(good):
        return good
    before = good[good < hidden[0]]
    after = good[good > hidden[0]]
    after = after[np.abs(after[:, None] - hidden[None, :]).min(axis=1) > margin]
    return np.concatenate([before, after]) if len(after) >= gap else before


#: Points of a nosing's detected extent sampled for the depth step it keeps.
_STEP_SAMPLES = 32


def _detected_samples(nosings: list[Nosing]) -> tuple[np.ndarray, np.ndarray]:
    """``_STEP_SAMPLES`` points evenly along each nosing's extent, and each one's line
    direction (both (N, 3), camera frame, metres), nosing after nosing."""
    u = (np.arange(_STEP_SAMPLES) + 0.5) / _STEP_SAMPLES
    pts = np.concatenate([n.line.centroid + (n.line.extent[0] + u[:, None] * (
        n.line.extent[1] - n.line.extent[0])) * n.line.direction for n in nosings])
    dirs = np.repeat(np.stack([n.line.direction for n in nosings]), _STEP_SAMPLES, axis=0)
    return pts, dirs


def _depth_steps_along(nosings: list[Nosing], pts: np.ndarray, supported: np.ndarray,
                       steps: np.ndarray, depth_cfg: DepthSamplingConfig) -> list[float]:
    """Each nosing's typical depth step across its line over its depth squared (1/m, signed,
    see :func:`~stairloc.inference.geometry.edges.edge_profile`; a surface's depth changes
    across a few pixels in proportion to z^2), from :func:`_detected_samples`' points and
    their edge support and steps: the median over the points that show its edge. A nosing
    whose own step is not known (too few such points, or a step within the depth noise) takes
    the smallest of the others' when they all share a sign; else 0.0, and it is not checked."""
    out = []
    for k, nosing in enumerate(nosings):
        sel = slice(k * _STEP_SAMPLES, (k + 1) * _STEP_SAMPLES)
        ok = supported[sel] & np.isfinite(steps[sel])
        good = steps[sel][ok] / pts[sel][ok, 2] ** 2
        ref = float(np.median(good)) if len(good) >= _STEP_SAMPLES // 4 else 0.0
        z = float(nosing.line.midpoint[2])
        out.append(ref if abs(ref) * z**2 > float(depth_cfg.sigma(z)) else 0.0)
    known = [r for r in out if r != 0.0]
    if known and (all(r > 0 for r in known) or all(r < 0 for r in known)):
        # A nosing too far, too short or too noisy for its own: the flight's smallest (the
        # step over z^2 changes slowly from one nosing to the next).
        weakest = min(known, key=abs)
        out = [r if r != 0.0 else weakest for r in out]
    return out


def _complete_flight(chain: list[Nosing], model: StepModel, depth: np.ndarray,
                     intr: Intrinsics, frame: GroundFrame, nosing_dir_g: np.ndarray,
                     run_axis_g: np.ndarray, cfg: StairGeometryConfig,
                     depth_cfg: DepthSamplingConfig) -> tuple[list[Nosing], list[int]]:
    """Add the nosings the step model predicts where the depth image shows them but the line
    detector did not: gaps inside the detected run, then onwards up (or down) the flight, then
    back towards the camera down to the floor.

    A predicted nosing (the step model's s and h, the nearest detected nosing's extent along
    the nosing direction) is accepted when at least ``complete_min_support`` of its samples show
    an edge; beyond the detected nosings, the first one that fails ends the search that way.
    Its points are then measured along its image segment like a detected one's. Returns the
    nosings and their step indices, in order.
    """
    if cfg.complete_max_steps <= 0 or len(chain) < 2:
        return chain, model.index.tolist()
    out = dict(zip(model.index.tolist(), chain, strict=True))
    ref = chain[0]
    t_mid = float(frame.to_ground(ref.line.midpoint[None])[0] @ nosing_dir_g)
    t = np.linspace(t_mid - 0.5 * ref.line.length, t_mid + 0.5 * ref.line.length, 64)

    def predicted(ks: list[int]) -> np.ndarray:
        """Samples (K, 64, 3), camera frame, along the predicted nosings ``ks``."""
        k_arr = np.asarray(ks, dtype=np.float64)
        base = ((model.s0 + k_arr * model.run_m)[:, None] * run_axis_g[None, :]
                - (model.h0 + k_arr * model.rise_m)[:, None] * np.array([0.0, 1.0, 0.0]))
        return frame.to_camera((base[:, None, :] + t[None, :, None] * nosing_dir_g)
                               .reshape(-1, 3)).reshape(len(ks), len(t), 3)

    accepted = _supported_predictions(predicted, _completion_ways(model, out, frame, cfg),
                                      frame.to_camera(nosing_dir_g[None])[0], depth, intr, cfg,
                                      depth_cfg)
    out.update(_measured_nosings(accepted, model, depth, intr, frame, run_axis_g, cfg,
                                 depth_cfg))
    keys = sorted(out)
    return [out[k] for k in keys], keys


def _completion_ways(model: StepModel, known: dict[int, Nosing], frame: GroundFrame,
                     cfg: StairGeometryConfig) -> dict[str, list[int]]:
    """The step indices to look for: "gaps" inside the detected run, "onward" past the last,
    "back" towards the camera from the first while above the floor. Backwards only with a known
    floor: a step predicted at floor level is no edge in depth, but a floor crease or clutter
    there can look like one (the line detector often misses the lowest steps, seen against the
    floor, or behind something in front of them)."""
    last = int(model.index[-1])
    ways = {"gaps": [k for k in range(1, last) if k not in known],
            "onward": list(range(last + 1, last + cfg.complete_max_steps + 1)), "back": []}
    if frame.camera_height_m is not None:
        for k in range(-1, -cfg.complete_max_steps - 1, -1):
            if frame.camera_height_m + model.h0 + k * model.rise_m < 0.5 * abs(model.rise_m):
                break                  # a nosing there would lie at or below the floor
            ways["back"].append(k)
    return ways


def _supported_predictions(predicted, ways: dict[str, list[int]], line_dir: np.ndarray,
                           depth: np.ndarray, intr: Intrinsics, cfg: StairGeometryConfig,
                           depth_cfg: DepthSamplingConfig) -> list[tuple[int, np.ndarray]]:
    """(step index, its supported samples) of the predicted nosings the depth shows. Each way
    but the gaps ends at its first unsupported prediction, mostly within a step or two, so its
    predictions are judged a few at a time (one edge_support call each), more while they keep
    being accepted."""
    judged: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def judge(ks: list[int]) -> None:
        pts = predicted(ks)
        flat = pts.reshape(-1, 3)
        ok = edge_support(flat, line_dir, depth, intr,
                          _line_tolerance(flat[:, 2], cfg, depth_cfg), depth_cfg)
        for k, p_k, ok_k in zip(ks, pts, ok.reshape(len(ks), -1), strict=True):
            judged[k] = (p_k, ok_k)

    first = ways["gaps"] + ways["onward"][:2] + ways["back"][:2]
    if not first:
        return []
    judge(first)
    accepted = []
    for way in ("gaps", "onward", "back"):
        ks = ways[way]
        for n_k, k in enumerate(ks):
            if k not in judged:
                judge(ks[n_k:2 * n_k + 2])
            pts_k, ok_k = judged[k]
            if ok_k.mean() >= cfg.complete_min_support:
                accepted.append((k, pts_k[ok_k]))
            elif way != "gaps":
                break
    return accepted


def _measured_nosings(accepted: list[tuple[int, np.ndarray]], model: StepModel,
                      depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                      run_axis_g: np.ndarray, cfg: StairGeometryConfig,
                      depth_cfg: DepthSamplingConfig) -> dict[int, Nosing]:
    """The accepted predictions as nosings: each measured along its image segment (one depth
    sampling and one robust fit for all); where too few samples have depth, or the measured
    points lie off the step model's nosing by more than its tolerance (something in front of
    the flight is nearer along those pixels: a bush's top read 1.3 m short of its step), the
    predicted points that showed an edge stand."""
    if not accepted:
        return {}
    seen_all = [seen for _, seen in accepted]
    segs = np.stack([project(seen[[0, -1]], intr).reshape(-1) for seen in seen_all])
    samples = sample_segments_depth(depth, segs, depth_cfg, with_floor=True)
    floors = [0.0] * len(accepted)
    measurable = [a for a, (_, d, _) in enumerate(samples)
                  if len(d) >= cfg.min_points_per_segment]
    if measurable:
        measured = [unproject(*samples[a][:2], intr) for a in measurable]
        fits = fit_lines_robust(measured, _line_tolerance(
            ragged_median([samples[a][1] for a in measurable]), cfg, depth_cfg))
        for a, pts, (_, inl) in zip(measurable, measured, fits, strict=True):
            k = accepted[a][0]
            g = frame.to_ground(pts[inl])
            s_off = float(np.mean(g @ run_axis_g)) - (model.s0 + k * model.run_m)
            h_off = -float(np.mean(g[:, 1])) - (model.h0 + k * model.rise_m)
            tol = _step_tolerance(cfg, float(np.mean(pts[inl, 2])))
            if max(abs(s_off), abs(h_off)) <= tol:
                seen_all[a] = pts[inl]
                floors[a] = samples[a][2]
    kept = [(k, seen, f) for (k, _), seen, f in zip(accepted, seen_all, floors, strict=True)
            if len(seen) >= 2]
    return {k: Nosing.from_points(seen, [], _with_rms_floor(fit, f), frame, run_axis_g)
            for (k, seen, f), fit in zip(kept, fit_lines([seen for _, seen, _ in kept]),
                                         strict=True)}


def _with_rms_floor(fit: LineFit, floor_m: float) -> LineFit:
    """``fit`` with its residual at least ``floor_m`` (metres): points whose depth comes from a
    fitted surface lie on one line, and their line's errors must still say what the surface
    fit's did (:func:`~stairloc.inference.geometry.depth.sample_segments_depth`)."""
    return fit if floor_m <= fit.rms else dataclasses.replace(fit, rms=floor_m)


def _per_pixel_mean(chain: list[Nosing], intr: Intrinsics, samples: int = 256
                    ) -> tuple[np.ndarray, float]:
    """Mean of points taken once per image pixel along each nosing's fitted 3D extent.

    This is the paper's mean point of the nosing pixels, but read off the fitted lines rather
    than the raw samples, so that depth holes along a nosing do not pull the mean towards the
    part that happened to have depth. Returns (mean point, number of pixels it averages).
    """
    total, weight = np.zeros(3), 0.0
    for n in chain:
        t = np.linspace(n.line.extent[0], n.line.extent[1], samples)
        pts = n.line.centroid + t[:, None] * n.line.direction
        px = project(pts, intr)
        step = np.hypot(*np.diff(px, axis=0).T)
        if not np.all(np.isfinite(step)):
            continue
        w = np.concatenate([[0.0], step]) + np.concatenate([step, [0.0]])
        total += (w[:, None] * pts).sum(axis=0) / 2
        weight += w.sum() / 2
    if weight <= 0:
        pts = np.concatenate([n.points for n in chain])
        return pts.mean(axis=0), float(len(pts))
    return total / weight, weight


def _drop_behind(nosing: Nosing, segments: np.ndarray, depth: np.ndarray, intr: Intrinsics,
                 frame: GroundFrame, run_axis_g: np.ndarray, cfg: StairGeometryConfig,
                 depth_cfg: DepthSamplingConfig) -> float | None:
    """How far (metres) the surface just beyond a nosing lies below it (a lower bound), or None.
    ``run_axis_g``: the level run direction, away from the camera, ground frame.

    Looks at a band of pixels on the far side of the nosing's image segments (the side towards
    which the ground-plane run axis projects). A pixel with depth gives the height of what it
    sees. A pixel without depth (when ``brink_unseen_is_drop``) says the surface along its ray
    is beyond the sensor's range: on a descending ray that puts it below the ray's height at
    maximum range, which bounds the drop from below (a floor continuing at the brink's level
    would have been seen, nearer). Returns None when too few pixels say anything.
    """
    mid = nosing.line.midpoint
    run_axis_cam = frame.to_camera(run_axis_g[None])[0]
    p0, p1 = project(np.stack([mid, mid + 0.2 * run_axis_cam]), intr)
    away = p1 - p0
    if not np.all(np.isfinite(away)) or np.linalg.norm(away) < 1e-6:
        return None
    heights, n_expected = [], 0
    for k in nosing.segment_ids:
        seg = segments[k]
        d = seg[2:] - seg[:2]
        normal = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-9)
        if normal @ away < 0:
            normal = -normal
        px, z = sample_behind(depth, seg, normal, cfg.brink_band_px, depth_cfg)
        n_expected += max(1, int(np.linalg.norm(d) / 2)) * (cfg.brink_band_px[1]
                                                          - cfg.brink_band_px[0] + 1)
        seen = np.isfinite(z)
        if cfg.brink_unseen_is_drop:
            z = np.where(seen, z, depth_cfg.max_range_m)
            keep = np.ones(len(z), dtype=bool)
        else:
            keep = seen
        if keep.any():
            g = frame.to_ground(unproject(px[keep], z[keep], intr))
            beyond = g @ run_axis_g > nosing.s
            heights.append(-g[beyond, 1])
    if not heights:
        return None
    hb = np.concatenate(heights)
    if len(hb) < cfg.brink_min_fraction * n_expected:
        return None
    return float(nosing.h - np.median(hb))


def _direction(height_first: float | None, height_next: float | None, trend_rise: float | None,
               brink_drop: float | None, cfg: StairGeometryConfig
               ) -> tuple[str, str | None, str | None]:
    """(direction, from height, from trend): up, down or ambiguous as the paper's epsilon rule.

    From height (needs a camera height): the first nosing's height above the floor, or, when it
    is at floor level (a brink), the next nosing's or the drop behind it. From trend: the sign of
    the step model's rise, or a drop behind the brink. Both known and disagreeing: ambiguous.
    """
    eps = cfg.direction_epsilon_m

    def classify(h: float | None) -> str | None:
        if h is None:
            return None
        return "up" if h > eps else "down" if h < -eps else None

    from_height = None
    if height_first is not None:
        from_height = classify(height_first)
        if from_height is None and height_next is not None:
            from_height = classify(height_next)
        if from_height is None and brink_drop is not None and brink_drop > cfg.brink_drop_min_m:
            from_height = "down"
    from_trend = classify(trend_rise)
    if from_trend is None and brink_drop is not None and brink_drop > cfg.brink_drop_min_m:
        from_trend = "down"
    if from_height and from_trend:
        return (from_height if from_height == from_trend else "ambiguous"), from_height, from_trend
    return from_height or from_trend or "ambiguous", from_height, from_trend


def _overlapping(chain: list[Nosing], frame: GroundFrame, nosing_dir_g: np.ndarray,
                 min_share: float) -> bool:
    """Whether every nosing shares at least ``min_share`` of its extent along the nosing
    direction (ground frame) with the flight's widest nosing. A flight's nosings run side by
    side over its width (something standing in front of it may hide any part of any of them,
    so neighbours need not overlap one another); edges that only happen to be spaced like
    steps (the tops of scattered boxes, texture lines far apart across the ground) do not."""
    if min_share <= 0 or len(chain) < 2:
        return True
    spans = [nosing_span(n, frame, nosing_dir_g) for n in chain]
    w0, w1 = max(spans, key=lambda ab: ab[1] - ab[0])
    for a0, a1 in spans:
        if min(a1, w1) - max(a0, w0) < min_share * max(a1 - a0, 1e-6):
            return False
    return True


def _centred_on(nosing: Nosing, widest: Nosing, frame: GroundFrame,
                nosing_dir_g: np.ndarray) -> np.ndarray:
    """The point of ``nosing``'s line (camera frame, metres) level with the middle of the
    flight's widest nosing along the nosing direction.

    A flight's nosings share their ends; the lowest is the one most often cut short (by
    something standing in front of it, or where the line detector lost it against the floor),
    and its own midpoint then lies off the flight's centre line.
    """
    line = nosing.line
    if nosing is widest:
        return line.midpoint
    along = float(frame.to_ground(line.direction[None])[0] @ nosing_dir_g)
    if abs(along) < 0.5:          # not along the flight's nosing direction: keep its own
        return line.midpoint
    target = float(frame.to_ground(widest.line.midpoint[None])[0] @ nosing_dir_g)
    here = float(frame.to_ground(line.centroid[None])[0] @ nosing_dir_g)
    return line.centroid + ((target - here) / along) * line.direction


def _first_step_se(nosing: Nosing, intr: Intrinsics, cfg: StairGeometryConfig) -> np.ndarray:
    """Per-axis 1-sigma error (camera frame, metres) of a nosing's midpoint."""
    z = float(nosing.line.midpoint[2])
    along = cfg.endpoint_sigma_px * z / intr.fx / math.sqrt(2.0)
    perp = max(nosing.line.rms, 1e-4) / math.sqrt(nosing.line.n)
    d = nosing.line.direction
    cov = perp**2 * (np.eye(3) - np.outer(d, d)) + along**2 * np.outer(d, d)
    return np.sqrt(np.diag(cov))


@dataclass
class _Flight:
    """The nosings found to be one flight, as estimate_stair's steps hand them on."""

    chain: list[Nosing]             # nearest first
    model: StepModel | None         # None for a lone brink
    kind: str                       # "steps" or "brink"
    drop: float | None              # metres below a brink (brinks only)
    n_steps: int
    #: 1-sigma error (metres) of the floor's height where it was found in depth rather than
    #: given as the camera height (0 otherwise).
    floor_se: float = 0.0


def _ground_yaw(lines: list[_SegmentLine], cfg: StairGeometryConfig
                ) -> tuple[list[_SegmentLine], np.ndarray, np.ndarray, float]:
    """The lines that agree on one direction on the ground (RANSAC over their axial angles),
    their angles and weights, and the stair yaw: their weighted axial mean (radians)."""
    angles = np.array([ln.ground_angle for ln in lines])
    # Weights: inverse variance of each line's ground angle, so that short, noisy pieces count
    # little; tolerances: the configured one, or 2.5 sigma of an uncertain line.
    angle_se = np.array([max(ln.line.angle_standard_error(), 1e-4) for ln in lines])
    weights = 1.0 / angle_se**2
    # The consensus with the most depth samples along its lines wins (the weights only average
    # it): a few short, precise lines of clutter must not outvote the long nosings.
    keep = ransac_axial(angles, weights,
                        np.maximum(math.radians(cfg.ground_angle_tolerance_deg), 2.5 * angle_se),
                        support=np.array([ln.line.n for ln in lines], dtype=np.float64))
    lines = [ln for ln, k in zip(lines, keep, strict=True) if k]
    angles, weights = angles[keep], weights[keep]
    yaw, _ = axial_mean(angles, weights)
    return lines, angles, weights, yaw


def _yaw_se(lines: list[_SegmentLine], angles: np.ndarray, weights: np.ndarray,
            yaw: float) -> float:
    """1-sigma error of the yaw (radians): the larger of the lines' own angle errors combined
    and their spread about the mean."""
    within = 1.0 / math.sqrt(sum(1.0 / max(ln.line.angle_standard_error(), 1e-6) ** 2
                                 for ln in lines))
    between = 0.0
    if len(lines) > 1:
        spread = np.sqrt(np.average(wrap_axial(angles - yaw) ** 2, weights=weights))
        between = float(spread) / math.sqrt(len(lines) - 1)
    return max(within, between)


def _step_tolerance(cfg: StairGeometryConfig, distance_m: float) -> float:
    """How far (metres) a nosing may lie off the step model at ``distance_m`` from the camera."""
    return cfg.step_tolerance_m + cfg.step_tolerance_rel * distance_m


def _step_chain(nosings: list[Nosing], cfg: StairGeometryConfig
                ) -> tuple[StepModel | None, list[Nosing]]:
    """The step model of ``nosings`` (:func:`~stairloc.inference.geometry.steps.fit_step_model`)
    and its members in step order."""
    s = np.array([n.s for n in nosings])
    h = np.array([n.h for n in nosings])
    tol = _step_tolerance(cfg, float(np.median(s))) if len(s) else 0.0
    model = fit_step_model(
        s, h, np.array([n.s_se for n in nosings]), np.array([n.h_se for n in nosings]),
        cfg.run_range_m, cfg.rise_range_m, tol)
    return model, ([nosings[i] for i in model.members] if model is not None else [])


def _find_flight(nosings: list[Nosing], segments: np.ndarray, depth: np.ndarray,
                 intr: Intrinsics, frame: GroundFrame, run_axis_g: np.ndarray,
                 cfg: StairGeometryConfig, depth_cfg: DepthSamplingConfig,
                 counts: dict[str, int]) -> _Flight | str:
    """The nosings with a consistent rise and run (at least ``min_nosings``), or else a
    descending flight's brink with a measured drop behind it; the reason when neither."""
    model, chain = _step_chain(nosings, cfg)
    if (model is not None and model.rise_m > 0 and frame.camera_height_m is not None
            and cfg.ascending_floor_fraction > 0):
        # An ascending flight has no nosing on the floor: its first is a rise above it. A floor
        # edge (a crease, the foot of a crate or a bench) taken for the first nosing is left
        # out and the rest fitted again.
        # The chain fitted again may take in another floor edge: left out too, until none.
        left_out: list[Nosing] = []
        while model is not None and model.rise_m > 0:
            floor_level = cfg.ascending_floor_fraction * model.rise_m
            on_floor = [n for n in chain if frame.camera_height_m + n.h < floor_level]
            if not on_floor:
                break
            left_out += on_floor
            model, chain = _step_chain([n for n in nosings
                                        if all(n is not f for f in left_out)], cfg)
        if left_out:
            counts["floor_nosings"] = len(left_out)
    if len(chain) >= cfg.min_nosings:
        return _Flight(chain, model, "steps", None, model.n_steps)
    # A descending flight seen from a level camera: little more than its brink. Accept the
    # nearest nosing when the surface just beyond it lies well below it (any nosing: a brink
    # lies on the floor).
    brink = chain[0] if chain else min(nosings, key=lambda n: n.s)
    drop = _drop_behind(brink, segments, depth, intr, frame, run_axis_g, cfg, depth_cfg)
    at_floor = True
    if frame.camera_height_m is not None:
        at_floor = abs(frame.camera_height_m + brink.h) <= cfg.direction_epsilon_m
    if drop is None or drop < cfg.brink_drop_min_m or not at_floor:
        counts["step_model"] = len(chain)
        n_found = len(chain) if chain else (1 if nosings else 0)
        return (f"only {n_found} nosing(s) with a consistent rise and run "
                f"(need {cfg.min_nosings}) and no brink with a drop behind it")
    if not chain or chain[0] is not brink or (model is not None and model.rise_m > 0):
        chain, model = [brink], None
    return _Flight(chain, model, "brink", drop, model.n_steps if model is not None else 1)


def _floor_in_front(flight: _Flight, depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                    nosing_dir_g: np.ndarray, run_axis_g: np.ndarray,
                    depth_cfg: DepthSamplingConfig) -> FloorEstimate | None:
    """The floor in depth in front of an ascending flight's first nosing seen, across the
    flight's width (its nosings' spans along it, :func:`nosing_span`), or None."""
    first, model = flight.chain[0], flight.model
    spans = [nosing_span(n, frame, nosing_dir_g) for n in flight.chain]
    line = first.line
    along = float(frame.to_ground(line.direction[None])[0] @ nosing_dir_g)
    if abs(along) < 0.5:                     # a first "nosing" running along the run
        return None
    start = float(frame.to_ground(line.centroid[None])[0] @ nosing_dir_g)
    t = (np.array([min(lo for lo, _ in spans), max(hi for _, hi in spans)]) - start) / along
    return floor_in_front(line.centroid + np.outer(t, line.direction), first.h, model.rise_m,
                          model.run_m, first.s, depth, intr, frame, nosing_dir_g, run_axis_g,
                          depth_cfg)


def _grow_flight(flight: _Flight, depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                 nosing_dir_g: np.ndarray, run_axis_g: np.ndarray, cfg: StairGeometryConfig,
                 depth_cfg: DepthSamplingConfig, counts: dict[str, int]) -> _Flight | str:
    """The flight with the nosings depth shows but the lines missed, every nosing grown to its
    edge's ends; the reason when its nosings do not overlap like one flight's."""
    chain, n_steps = flight.chain, flight.n_steps
    if flight.model is not None and len(chain) >= cfg.min_nosings:
        chain, indices = _complete_flight(chain, flight.model, depth, intr, frame, nosing_dir_g,
                                          run_axis_g, cfg, depth_cfg)
        counts["completed"] = len(chain)
        n_steps = indices[-1] - indices[0] + 1
    chain = _extend_by_depth(chain, depth, intr, cfg, depth_cfg,
                             same_step=flight.kind == "steps",
                             behind_occluders=flight.kind == "steps")
    if flight.kind == "steps" and not _overlapping(chain, frame, nosing_dir_g,
                                                   cfg.min_nosing_overlap):
        counts["step_model"] = len(chain)
        return (f"nosings spaced like steps that do not overlap along the flight "
                f"({len(chain)}; not one staircase)")
    return dataclasses.replace(flight, chain=chain, n_steps=n_steps)


def _position(chain: list[Nosing], intr: Intrinsics, cfg: StairGeometryConfig
              ) -> tuple[np.ndarray, np.ndarray]:
    """The paper's position (camera frame, metres) and its per-axis 1-sigma error.

    The error of the mean point: the points' scatter about their own nosing lines (the noise),
    not their spread over the staircase (the structure), over sqrt(count); plus the
    uncertainty of where each nosing ends, which moves the mean along the nosings.
    """
    position, _ = _per_pixel_mean(chain, intr)
    n_points = sum(len(n.points) for n in chain)
    resid = np.concatenate([n.line.residuals(n.points) for n in chain])
    noise_var = np.mean(resid**2, axis=0) / n_points
    ends_var = np.zeros(3)
    for n in chain:
        sigma_end = cfg.endpoint_sigma_px * float(n.line.midpoint[2]) / intr.fx
        ends_var += (0.5 * sigma_end * n.line.direction) ** 2 * 2 / len(chain) ** 2
    return position, np.sqrt(noise_var + ends_var)


def _stair_rotation(frame: GroundFrame, nosing_dir_g: np.ndarray) -> np.ndarray:
    """camera_R_stair (3 x 3): x along the nosings, y along gravity, z = x cross y."""
    x_cam = frame.to_camera(nosing_dir_g[None])[0]
    y_cam = frame.gravity
    return np.column_stack((x_cam, y_cam, np.cross(x_cam, y_cam)))


def _heights_and_direction(flight: _Flight, frame: GroundFrame, cfg: StairGeometryConfig
                           ) -> tuple[float | None, float | None, tuple[str, str | None,
                                                                        str | None]]:
    """The first nosing's height above the floor and its error (None without a camera
    height), and (direction, from height, from trend)."""
    chain, model = flight.chain, flight.model
    height_first = height_next = height_se = None
    if frame.camera_height_m is not None:
        height_first = frame.camera_height_m + chain[0].h
        height_se = math.hypot(chain[0].h_se, flight.floor_se)
        if len(chain) > 1:
            height_next = frame.camera_height_m + chain[1].h
    trend = model.rise_m if model is not None and len(chain) > 1 else None
    return height_first, height_se, _direction(height_first, height_next, trend, flight.drop,
                                               cfg)


def estimate_stair(segments: np.ndarray, depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                   cfg: StairGeometryConfig = StairGeometryConfig(),
                   depth_cfg: DepthSamplingConfig = DepthSamplingConfig(),
                   memo: SegmentLineMemo | None = None) -> GeometryResult:
    """Localize a staircase from parallel image segments (N, 4) [u0, v0, u1, v1] and depth.

    The steps: each segment's 3D line; the lines' common direction on the ground (the yaw);
    nosings (lines grouped along the run); a flight (a step model, or a brink with a drop);
    the flight completed and grown from depth; position, orientation, direction and errors.

    Args:
        segments: the parallel segments, full-image pixels.
        depth: (H, W) z-depth in metres aligned with the image the segments come from.
        intr: the intrinsics of that image.
        frame: gravity-aligned frame (and camera height, if known).
        memo: segments' 3D lines measured earlier in this frame (see :data:`SegmentLineMemo`);
            the new ones are added to it.
    Returns:
        A :class:`GeometryResult`: the estimate in the camera frame, or None and the reason.
    """
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    if len(segments) == 0:
        return _no_stair("no parallel segments")
    lines, dropped = _segment_lines(segments, depth, intr, frame, cfg, depth_cfg, memo)
    counts = {"parallel_segments": len(segments), "no_depth": dropped["depth"],
              "not_straight_3d": dropped["not_straight"],
              "not_horizontal": dropped["not_horizontal"], "horizontal_lines": len(lines)}
    if not lines:
        why = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in dropped.items() if v)
        return _no_stair(f"no segment gave a horizontal 3D line ({why})", counts)
    lines, angles, weights, yaw = _ground_yaw(lines, cfg)
    nosing_dir_g = np.array([math.cos(yaw), 0.0, math.sin(yaw)])
    run_axis_g = np.array([-math.sin(yaw), 0.0, math.cos(yaw)])   # level, away from the camera
    nosings = _nosings(lines, segments, intr, frame, run_axis_g, cfg)
    counts["ground_inliers"] = len(lines)
    counts["nosings"] = len(nosings)
    flight = _find_flight(nosings, segments, depth, intr, frame, run_axis_g, cfg, depth_cfg,
                          counts)
    if (not isinstance(flight, str) and frame.camera_height_m is None and cfg.floor_from_depth
            and flight.kind == "steps" and flight.model.rise_m > 0):
        floor = _floor_in_front(flight, depth, intr, frame, nosing_dir_g, run_axis_g, depth_cfg)
        if floor is not None:
            counts["floor_from_depth_cm"] = round(-100 * floor.height_m)
            frame = dataclasses.replace(frame, camera_height_m=-floor.height_m)
            # The floor edge rule, with this floor: a first "nosing" level with it goes.
            flight = _find_flight(nosings, segments, depth, intr, frame, run_axis_g, cfg,
                                  depth_cfg, counts)
            if not isinstance(flight, str):
                flight = dataclasses.replace(flight, floor_se=floor.se_m)
    if not isinstance(flight, str):
        flight = _grow_flight(flight, depth, intr, frame, nosing_dir_g, run_axis_g, cfg,
                              depth_cfg, counts)
    if isinstance(flight, str):
        return _no_stair(flight, counts)
    counts["step_model"] = len(flight.chain)
    if flight.kind == "steps":
        share, seen = see_through_share(flight.chain, depth, intr, frame, nosing_dir_g,
                                        run_axis_g, cfg.see_through_tolerance_m, depth_cfg,
                                        (flight.model.run_m, flight.model.rise_m)
                                        if cfg.see_through_riser_gaps else None)
        counts["see_through_pct"] = round(100 * share)
        if seen >= cfg.see_through_min_samples and share > cfg.max_see_through:
            return _no_stair(f"{100 * share:.0f}% of the depth between the nosings lies beyond "
                             f"them (shelves or an open frame, not steps)", counts)
    yaw_se = _yaw_se(lines, angles, weights, yaw)
    if flight.kind == "brink" and math.degrees(yaw_se) > cfg.brink_max_yaw_std_deg:
        return _no_stair(f"only a brink, and its yaw is uncertain (std "
                         f"{math.degrees(yaw_se):.1f} deg > {cfg.brink_max_yaw_std_deg:g})",
                         counts)
    estimate = _estimate(flight, frame, intr, nosing_dir_g, yaw, yaw_se, cfg)
    kept = np.array(sorted(k for n in flight.chain for k in n.segment_ids), dtype=int)
    return GeometryResult(estimate, None, kept, counts)


def _hidden_steps(flight: _Flight, height_first: float | None, cfg: StairGeometryConfig) -> int:
    """How many steps of an ascending flight lie hidden below its first nosing seen: its height
    above the floor is k rises for k >= 2, so k - 1 nosings below it were not seen (something
    stands in front of them, or the lines lost them against the floor).

    k counts only where the measurements fix it: the height lies within
    ``hidden_step_tolerance`` of a rise from k rises, and so would twice its 1-sigma error
    (the first nosing's height error and k times the rise's). A far flight's few nosings
    leave k open (four at 5 m: 2 sigma 5.6 cm against a tolerance of 3.5 cm), and a wrong k
    puts the first step a run or more off. 0 without a camera height, for a brink or a descending
    flight, and beyond ``max_hidden_steps``."""
    model = flight.model
    if (flight.kind != "steps" or model is None or height_first is None or model.rise_m <= 0
            or cfg.max_hidden_steps == 0):
        return 0
    k = round(height_first / model.rise_m)
    tolerance = cfg.hidden_step_tolerance * model.rise_m
    sigma = math.hypot(flight.chain[0].h_se, k * model.rise_se)
    if (k < 2 or k - 1 > cfg.max_hidden_steps or 2.0 * sigma > tolerance
            or abs(height_first - k * model.rise_m) > tolerance):
        return 0
    return k - 1


def _estimate(flight: _Flight, frame: GroundFrame, intr: Intrinsics, nosing_dir_g: np.ndarray,
              yaw: float, yaw_se: float, cfg: StairGeometryConfig) -> StairEstimate:
    """The reported estimate of a flight (camera frame, metres, degrees)."""
    chain, model = flight.chain, flight.model
    position, position_se = _position(chain, intr, cfg)
    R = _stair_rotation(frame, nosing_dir_g)
    height_first, height_se, (direction, from_height, from_trend) = _heights_and_direction(
        flight, frame, cfg)
    # Widths along the flight's nosing direction: a line that runs off it (a riser's side
    # edge among the completed nosings) may be long in 3D and still span little of the flight.
    widths = [hi - lo for lo, hi in (nosing_span(n, frame, nosing_dir_g) for n in chain)]
    w_idx = int(np.argmax(widths))
    first = _centred_on(chain[0], chain[w_idx], frame, nosing_dir_g)
    first_se = _first_step_se(chain[0], intr, cfg)
    hidden = _hidden_steps(flight, height_first, cfg)
    if hidden:
        # The step model's lowest step: ``hidden`` runs nearer and rises lower, level.
        run_axis_g = np.array([-nosing_dir_g[2], 0.0, nosing_dir_g[0]])
        run_cam = frame.to_camera(run_axis_g[None])[0]
        first = first + hidden * (model.rise_m * frame.gravity - model.run_m * run_cam)
        first_se = np.sqrt(first_se**2 + (hidden * model.run_se * run_cam) ** 2
                           + (hidden * model.rise_se * frame.gravity) ** 2)
        height_first -= hidden * model.rise_m
        height_se = math.hypot(height_se, hidden * model.rise_se)
    return StairEstimate(
        position_m=position.tolist(),
        first_step_m=first.tolist(),
        yaw_deg=math.degrees(yaw),
        quaternion_xyzw=matrix_to_quaternion(R).tolist(),
        direction=direction,
        height_m=height_first,
        rise_m=abs(model.rise_m) if model is not None else None,
        run_m=model.run_m if model is not None else None,
        width_m=float(widths[w_idx]),
        n_steps=flight.n_steps + hidden,
        hidden_steps=hidden,
        std={
            "position_m": position_se.tolist(),
            "first_step_m": first_se.tolist(),
            "yaw_deg": math.degrees(yaw_se),
            "height_m": height_se,
            "rise_m": model.rise_se if model is not None else None,
            "run_m": model.run_se if model is not None else None,
            "width_m": cfg.endpoint_sigma_px * float(chain[w_idx].line.midpoint[2]) / intr.fx,
        },
        direction_from_height=from_height,
        direction_from_trend=from_trend,
        kind=flight.kind,
        rotation=R.tolist(),
    )


def estimate_brink(edge: BrinkEdge, depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                   cfg: StairGeometryConfig = StairGeometryConfig(),
                   depth_cfg: DepthSamplingConfig = DepthSamplingConfig()) -> GeometryResult:
    """A descending flight's estimate from its brink measured in depth (a lone brink, no step
    model), or None and the reason: when the drop beyond it is below ``brink_drop_min_m`` or
    its yaw is less certain than ``brink_max_yaw_std_deg``. Camera frame, metres.

    The edge's ends are grown along its line while depth shows an edge there
    (:func:`_extend_by_depth`): seen at an angle, the flight's outer end looks onto the
    stairwell's side wall, hardly below the floor, where no column shows a drop."""
    counts = {"brink_columns": edge.columns}
    if edge.drop_m < cfg.brink_drop_min_m:
        return _no_stair(f"the floor edge in depth has too small a drop behind it "
                         f"({edge.drop_m:.2f} m < {cfg.brink_drop_min_m:g})", counts)
    if math.degrees(edge.yaw_se) > cfg.brink_max_yaw_std_deg:
        return _no_stair(f"only a brink, and its yaw is uncertain (std "
                         f"{math.degrees(edge.yaw_se):.1f} deg > {cfg.brink_max_yaw_std_deg:g})",
                         counts)
    nosing_dir_g = np.array([math.cos(edge.yaw), 0.0, math.sin(edge.yaw)])
    run_axis_g = np.array([-math.sin(edge.yaw), 0.0, math.cos(edge.yaw)])
    nosing = Nosing.from_points(edge.points, [], edge.line, frame, run_axis_g)
    chain = _extend_by_depth([nosing], depth, intr, cfg, depth_cfg)
    flight = _Flight(chain, None, "brink", edge.drop_m, 1)
    estimate = _estimate(flight, frame, intr, nosing_dir_g, edge.yaw, edge.yaw_se, cfg)
    counts["step_model"] = 1
    return GeometryResult(estimate, None, np.zeros(0, dtype=int), counts)
