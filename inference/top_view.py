"""Staircases seen from above, on the gravity-aligned ground (OpenCV drawing only).

One renderer for ``stairloc localize --top-view`` (one frame: its estimate over the region's
depth points), the demo's ``top_view.png`` (every scene's truth and estimate) and ``stairloc
run``'s map (:func:`draw_map_view`: the camera's path, every frame's estimate and the nodes, in
the world of the poses). A frame's plot axes are the ground frame's
(:class:`~stairloc.inference.geometry.gravity.GroundFrame`): x to the camera's right, z
forward and level, metres; the camera sits at the bottom centre. The legend is a panel beside
the plot, so it hides neither a tick nor a staircase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from stairloc.inference.geometry.gravity import GroundFrame
from stairloc.inference.visualize import LegendEntry, draw_legend, draw_text

#: BGR colours for staircases, in turn.
STAIR_COLOURS = [(80, 80, 230), (60, 180, 60), (230, 140, 30), (200, 60, 200), (30, 200, 220)]

_MARGIN = 20
_TRUTH_LINE = (40, 40, 40)
_LEGEND_W = 230


@dataclass(frozen=True)
class TopViewStair:
    """One staircase on the ground plane: its first nosing's middle (x, z) and yaw (the nosing's
    angle from the x axis, degrees), ground frame, metres. ``truth`` draws it thin and hollow
    (a reference), otherwise thick and filled (an estimate); ``n_steps`` nosings ``run_m``
    apart are drawn where the run is known."""

    label: str
    first_step_xz: tuple[float, float]
    yaw_deg: float
    width_m: float
    colour: tuple[int, int, int]
    truth: bool = False
    run_m: float | None = None
    n_steps: int = 1
    #: The run's direction on the plot (unit x, z); None: away from the camera at the origin.
    run_dir_xz: tuple[float, float] | None = None

    @staticmethod
    def from_estimate(estimate, frame: GroundFrame, label: str,
                      colour: tuple[int, int, int], truth: bool = False) -> TopViewStair:
        """A :class:`~stairloc.inference.geometry.stair.StairEstimate` (camera frame) or a dict
        with its fields (``first_step_m``, ``yaw_deg``, ``width_m``, ``run_m``, ``n_steps``), on
        the ground of ``frame``."""
        get = estimate.get if isinstance(estimate, dict) else (
            lambda k, d=None: getattr(estimate, k, d))
        g = frame.to_ground(np.asarray(get("first_step_m"), dtype=np.float64))[0]
        return TopViewStair(label, (float(g[0]), float(g[2])), float(get("yaw_deg")),
                            float(get("width_m") or 1.0), colour, truth, get("run_m"),
                            int(get("n_steps") or 1))


def top_view_extent(stairs: list[TopViewStair], points_xz: np.ndarray | None = None) -> float:
    """The depth (metres) a plot needs: the staircases whole with a metre beyond, or where
    there are none, most of the points; whole metres, at least 2."""
    far = [abs(s.first_step_xz[1]) + (s.run_m or 0.0) * (s.n_steps - 1) + 1.0 for s in stairs]
    far += [2.0 * abs(s.first_step_xz[0]) + s.width_m for s in stairs]
    if not stairs and points_xz is not None and len(points_xz):
        far += [float(np.percentile(points_xz[:, 1], 90)) + 0.3,
                2.0 * float(np.percentile(np.abs(points_xz[:, 0]), 90))]
    return float(max(2.0, math.ceil(max(far, default=2.0))))


def draw_top_view(stairs: list[TopViewStair], points_xz: np.ndarray | None = None,
                  size: int = 640, extent_m: float | None = None,
                  fov_deg: float | None = None, title: str | None = None,
                  legend: bool = True) -> np.ndarray:
    """BGR plot (``size`` high; ``size`` wide, plus a legend panel with ``legend``) of
    ``stairs`` over optional ground points (N, 2) = (x, z), metres, grey; ``fov_deg`` draws the
    camera's horizontal field of view; ``title`` goes on top of the plot. ``extent_m``: the
    depth shown (default: :func:`top_view_extent`)."""
    extent = extent_m if extent_m is not None else top_view_extent(stairs, points_xz)
    img = np.full((size, size + (_LEGEND_W if legend else 0), 3), 255, np.uint8)
    scale = (size - 2 * _MARGIN) / extent
    origin = (size // 2, size - _MARGIN)

    def px(x: float, z: float) -> tuple[int, int]:
        return int(round(origin[0] + x * scale)), int(round(origin[1] - z * scale))

    step = 1 if extent <= 8 else 2
    for m in range(0, int(extent) + 1, step):                         # grid, ticks
        cv2.line(img, px(-extent / 2, m), px(extent / 2, m), (225, 225, 225), 1)
        draw_text(img, f"{m} m", (4, px(0, m)[1] - 3), 0.4, (110, 110, 110), None)
    for x in range(-int(extent // 2), int(extent // 2) + 1, step):
        cv2.line(img, px(x, 0), px(x, extent), (235, 235, 235), 1)
        if x:
            draw_text(img, f"{x:+d}", (px(x, 0)[0] - 8, size - 4), 0.35, (110, 110, 110), None)
    if fov_deg is not None:
        half = math.radians(min(fov_deg, 170.0) / 2)
        for sign in (-1.0, 1.0):
            far = extent / max(math.cos(half), 1e-3)
            cv2.line(img, origin, px(sign * far * math.sin(half), far * math.cos(half)),
                     (200, 200, 200), 1, cv2.LINE_AA)
    if points_xz is not None and len(points_xz):
        u = np.rint(origin[0] + points_xz[:, 0] * scale).astype(int)
        v = np.rint(origin[1] - points_xz[:, 1] * scale).astype(int)
        inside = (u >= 0) & (u < size) & (v >= 0) & (v < size)
        img[v[inside], u[inside]] = (170, 170, 170)
    cv2.circle(img, origin, 6, (0, 0, 0), -1)                         # the camera
    # Estimates first, thick; truths over them, thin: neither hides the other.
    for stair in sorted(stairs, key=lambda st: st.truth):
        _draw_stair(img, stair, px)
    if title:
        draw_text(img, title, (50, 16), 0.45, (40, 40, 40), (255, 255, 255))
    if legend:
        add_legend_panel(img, size, stairs, points_xz is not None and len(points_xz) > 0)
    return img


def _draw_stair(img: np.ndarray, s: TopViewStair, px) -> None:
    """One staircase: its first nosing (thick for an estimate), the further ones thin, the
    run as an arrow; ``px`` maps ground (x, z) to plot pixels."""
    yaw = math.radians(s.yaw_deg)
    along = np.array([math.cos(yaw), math.sin(yaw)]) * s.width_m / 2
    if s.run_dir_xz is not None:
        run_dir = np.asarray(s.run_dir_xz, dtype=np.float64)
    else:
        run_dir = np.array([-math.sin(yaw), math.cos(yaw)])
        if run_dir[1] < 0:          # the run goes away from the camera
            run_dir = -run_dir
    first = np.asarray(s.first_step_xz, dtype=np.float64)
    steps = s.n_steps if s.run_m else 1
    # A truth: a thin dark line and a ring in its colour, visible on its estimate.
    line_colour = _TRUTH_LINE if s.truth else s.colour
    for k in range(steps):
        mid = first + k * (s.run_m or 0.0) * run_dir
        thick = (1 if s.truth else 3) if k == 0 else 1
        cv2.line(img, px(*(mid - along)), px(*(mid + along)), line_colour, thick, cv2.LINE_AA)
    if s.truth:
        cv2.circle(img, px(*first), 8, s.colour, 2, cv2.LINE_AA)
    else:
        cv2.circle(img, px(*first), 5, s.colour, -1, cv2.LINE_AA)
    if steps > 1:
        cv2.arrowedLine(img, px(*first), px(*(first + (steps - 1) * s.run_m * run_dir)),
                        s.colour, 1, cv2.LINE_AA, tipLength=0.08)


def add_legend_panel(img: np.ndarray, x0: int, stairs: list[TopViewStair], points: bool
                     ) -> None:
    """The legend of a top view, in place, in ``img``'s columns from ``x0`` on."""
    img[:, x0:] = 248
    cv2.line(img, (x0, 0), (x0, img.shape[0] - 1), (200, 200, 200), 1)
    panel = img[:, x0:]
    entries: list[LegendEntry] = []
    seen: set[str] = set()
    for s in stairs:
        if s.label not in seen:
            seen.add(s.label)
            entries.append((s.label, "line", s.colour))
    light = (235, 235, 235)
    entries += [("thick, filled: estimate", "dot", light)]
    if any(s.truth for s in stairs):
        entries.append(("thin dark line, ring: truth", "line", light))
    if points:
        entries.append(("depth in the region", "dot", (170, 170, 170)))
    entries.append(("camera; x right, z ahead", "dot", light))
    draw_legend(panel, entries, corner="top-left")


def draw_top_view_grid(panels: list[tuple[str, list[TopViewStair]]], panel_px: int = 320,
                       columns: int = 3) -> np.ndarray:
    """Top views side by side, one per (title, staircases), at one scale, with one legend:
    scenes at the same place do not hide one another."""
    stairs = [s for _, group in panels for s in group]
    extent = max([top_view_extent(group) for _, group in panels], default=2.0)
    cols = max(1, min(columns, len(panels)))
    rows = max(1, -(-len(panels) // cols))
    img = np.full((rows * panel_px, cols * panel_px + _LEGEND_W, 3), 255, np.uint8)
    for k, (title, group) in enumerate(panels):
        r, c = divmod(k, cols)
        img[r * panel_px:(r + 1) * panel_px, c * panel_px:(c + 1) * panel_px] = draw_top_view(
            group, size=panel_px, extent_m=extent, title=title, legend=False)
        cv2.rectangle(img, (c * panel_px, r * panel_px),
                      ((c + 1) * panel_px - 1, (r + 1) * panel_px - 1), (200, 200, 200), 1)
    add_legend_panel(img, cols * panel_px, stairs, False)
    return img


def frame_top_view(result, depth: np.ndarray, intr, size: int = 640,
                   max_points: int = 20000) -> np.ndarray:
    """Top view of one localization result (:class:`~stairloc.inference.pipeline.
    LocalizationResult`): its estimate over the depth points (metres) of its region (the whole
    image without one), on the result's ground frame."""
    from stairloc.inference.scene_cloud import region_points

    g = result.frame.to_ground(region_points(depth, intr, result.roi, max_points)[0])
    stairs = []
    e = result.estimate
    if e is not None:
        stairs.append(TopViewStair.from_estimate(e, result.frame, f"stair {e.direction}",
                                                 STAIR_COLOURS[1]))
        title = f"{e.direction}, yaw {e.yaw_deg:+.1f} deg, {e.n_steps} step(s)"
    else:
        title = "no stair"
    return draw_top_view(stairs, g[:, [0, 2]], size=size,
                         fov_deg=math.degrees(2 * math.atan2(intr.width / 2, intr.fx)),
                         title=title)


def draw_map_view(nodes: list[TopViewStair], path_xy: np.ndarray,
                  estimates: list[tuple[float, float, tuple[int, int, int]]] = (),
                  size: int = 640, title: str | None = None) -> np.ndarray:
    """BGR plan of a run in the world of its poses (x right, y up on the plot, metres, z up
    out of it): the camera's path ``path_xy`` (N, 2) (grey, start ring, end dot), each frame's
    estimate (x, y, colour) as a small cross, and the ``nodes`` (their ``first_step_xz`` and
    ``run_dir_xz`` read as world x, y) as :func:`draw_top_view` draws staircases, with a
    legend panel."""
    path_xy = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    pts = [path_xy] + [np.array([[x, y]]) for x, y, _ in estimates]
    for n in nodes:
        first = np.asarray(n.first_step_xz)
        far = first + (n.run_m or 0.0) * max(n.n_steps - 1, 0) * np.asarray(
            n.run_dir_xz if n.run_dir_xz is not None else (0.0, 0.0))
        pts += [first[None], far[None]]
    allp = np.concatenate(pts)
    if not len(allp):                  # frames without poses (a camera alone): an empty plan
        allp = np.zeros((1, 2))
    lo, hi = allp.min(axis=0) - 1.0, allp.max(axis=0) + 1.0
    extent = float(max(2.0, math.ceil(float((hi - lo).max()))))
    centre = 0.5 * (lo + hi)
    lo = centre - extent / 2
    img = np.full((size, size + _LEGEND_W, 3), 255, np.uint8)
    scale = (size - 2 * _MARGIN) / extent

    def px(x: float, y: float) -> tuple[int, int]:
        return (int(round(_MARGIN + (x - lo[0]) * scale)),
                int(round(size - _MARGIN - (y - lo[1]) * scale)))

    step = 1 if extent <= 8 else 2
    for m in range(int(math.floor(lo[0])), int(math.ceil(lo[0] + extent)) + 1):
        if m % step == 0:
            cv2.line(img, px(m, lo[1]), px(m, lo[1] + extent), (232, 232, 232), 1)
            draw_text(img, f"{m}", (px(m, lo[1])[0] - 4, size - 4), 0.35, (110, 110, 110),
                      None)
    for m in range(int(math.floor(lo[1])), int(math.ceil(lo[1] + extent)) + 1):
        if m % step == 0:
            cv2.line(img, px(lo[0], m), px(lo[0] + extent, m), (232, 232, 232), 1)
            draw_text(img, f"{m} m", (4, px(lo[0], m)[1] - 3), 0.35, (110, 110, 110), None)
    if len(path_xy):
        cv2.polylines(img, [np.array([px(*p) for p in path_xy], np.int32)], False,
                      (150, 150, 150), 2, cv2.LINE_AA)
        cv2.circle(img, px(*path_xy[0]), 6, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.circle(img, px(*path_xy[-1]), 5, (0, 0, 0), -1, cv2.LINE_AA)
    for x, y, colour in estimates:
        cv2.drawMarker(img, px(x, y), colour, cv2.MARKER_CROSS, 7, 1, cv2.LINE_AA)
    for node in nodes:
        _draw_stair(img, node, px)
    if title:
        draw_text(img, title, (50, 16), 0.45, (40, 40, 40), (255, 255, 255))
    img[:, size:] = 248
    cv2.line(img, (size, 0), (size, size - 1), (200, 200, 200), 1)
    entries: list[LegendEntry] = [(n.label, "line", n.colour) for n in nodes]
    entries += [("a frame's estimate", "dot", (120, 120, 120)),
                ("camera path (ring: start)", "line", (150, 150, 150)),
                ("world x right, y up; metres", "dot", (235, 235, 235))]
    draw_legend(img[:, size:], entries, corner="top-left")
    return img
