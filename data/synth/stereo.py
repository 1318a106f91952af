"""Active-stereo depth, simulated the way a RealSense D4xx makes it (``sensor.model: stereo``).

The analytic sensor model (:mod:`stairloc.data.synth.sensor`) perturbs exact depth; real D4xx
depth comes from matching two infrared views, and its artefacts follow from that: holes where
the views see different things or there is no texture, edges smeared over the matching window,
an invalid band on the left as wide as the disparity search, and the holes that aligning depth
to the colour camera opens behind foreground edges. So here:

1. two IR cameras, left and right of a horizontal baseline ``baseline_m`` (D435 50 mm, D455 95
   mm), with the colour camera ``rgb_offset_m`` to the right of the left one, are ray-cast
   against the scene; they share the colour camera's orientation and image size but see a
   wider field (``ir_hfov_deg``, 87° on D4xx against the colour camera's ~69°), so, as on the
   real sensor, most of the matcher's invalid left band falls outside the colour image;
2. each IR image is the surface's textured albedo (the colour render's, as grey) lit by ambient
   IR (the scene's ambient light, and the sun without shadows) plus the emitter's fixed
   pseudo-random dot pattern, projected from midway between the imagers and falling off with
   the square of the distance; auto-exposed, 8-bit, with read noise (the emitter's own
   shadows are not traced);
3. OpenCV's semi-global matcher (StereoSGBM) finds the disparity with sub-pixel precision;
   its sub-pixel error on surfaces (0.22-0.27 px: the parabola it fits to the costs pulls
   towards whole pixels) is scaled to ``disparity_noise_px`` (0.08 px, Intel's figure for the
   D4xx matcher on textured surfaces), :func:`calibrate_subpixel`; near edges, at creases and
   where it mismatched by a pixel or more its disparity is kept as it is
   (``stereo_raw_subpixel: true`` keeps it everywhere); depth = f b / d in the left IR camera;
4. that depth is reprojected into the colour camera as the SDK's alignment does: every depth
   pixel lands where its 3D point projects, the nearest winning, and colour pixels that no
   depth pixel reaches stay holes.

Everything is drawn from the scene's seed (the dot pattern from a fixed one: it is the
projector's), so a seed fixes the bytes.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from stairloc.data.synth.raycast import cast
from stairloc.data.synth.scene import Scene
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.registration import register_depth

#: Dot pattern canvas, relative to the image (the emitter's field is wider than the imagers').
_PATTERN_SCALE = 1.6
#: Block size of the matcher (pixels, odd) and its smoothness penalties per block pixel.
SGBM_BLOCK = 5
SGBM_P1, SGBM_P2 = 8, 32


@functools.lru_cache(maxsize=4)
def dot_pattern(width: int, height: int, spacing_px: float) -> np.ndarray:
    """The emitter's pattern (float32, peak 1) on a canvas ``_PATTERN_SCALE`` times the image:
    dots at random positions, one per ``spacing_px``² pixels on average, each a blurred spot of
    about a pixel. Fixed for a sensor (seed 0), as a projector's pattern is."""
    cw, ch = int(width * _PATTERN_SCALE), int(height * _PATTERN_SCALE)
    rng = np.random.default_rng(0)
    n = int(cw * ch / spacing_px**2)
    canvas = np.zeros((ch, cw), np.float32)
    canvas[rng.integers(0, ch, n), rng.integers(0, cw, n)] = 1.0
    canvas = cv2.GaussianBlur(canvas, (0, 0), 0.7)
    return canvas / max(float(canvas.max()), 1e-6)


def _ir_image(scene: Scene, hits, intr: Intrinsics, emitter_w: np.ndarray,
              rng: np.random.Generator) -> np.ndarray:
    """One IR camera's 8-bit image of the cast ``hits`` (see the module docstring, step 2)."""
    from stairloc.data.synth.render import surface_albedo

    cam, s, light = scene.camera, scene.sensor, scene.light
    h, w = hits.depth.shape
    albedo, _ = surface_albedo(scene, hits)
    grey = albedo.mean(axis=1)
    pts = hits.point.reshape(-1, 3)
    nrm = hits.normal.reshape(-1, 3)
    hit = hits.depth.reshape(-1) > 0
    ambient = np.full(len(pts), light.ambient)
    if light.sun_dir_w is not None:
        ambient += light.sun * np.clip(nrm @ light.sun_dir_w, 0.0, 1.0)
    # The emitter: a pinhole at emitter_w with the cameras' orientation; its pattern is defined
    # on a canvas _PATTERN_SCALE times the image, centred.
    rel = pts - emitter_w
    dist2 = np.maximum(np.sum(rel * rel, axis=1), 1e-6)
    xe = rel @ cam.world_R_camera                      # emitter frame (= camera orientation)
    z = np.where(xe[:, 2] > 1e-6, xe[:, 2], np.nan)
    pat = dot_pattern(w, h, s.emitter_dot_spacing_px)
    ph, pw = pat.shape
    map_x = (intr.fx * xe[:, 0] / z + intr.cx + (pw - w) / 2).astype(np.float32)
    map_y = (intr.fy * xe[:, 1] / z + intr.cy + (ph - h) / 2).astype(np.float32)
    map_x, map_y = np.nan_to_num(map_x, nan=-1.0), np.nan_to_num(map_y, nan=-1.0)
    dots = cv2.remap(pat, map_x.reshape(h, w), map_y.reshape(h, w), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0).reshape(-1)
    incidence = np.clip(-np.sum(rel * nrm, axis=1) / np.sqrt(dist2), 0.0, 1.0)
    radiance = grey * (ambient + s.emitter_power * dots * incidence / dist2)
    radiance = np.where(hit, radiance, 0.0)
    # Auto exposure: the 98th percentile of what was hit at 80 % of full scale.
    ref = float(np.percentile(radiance[hit], 98)) if hit.any() else 1.0
    img = radiance.reshape(h, w) * (0.8 / max(ref, 1e-6))
    img += rng.normal(0.0, s.ir_noise, img.shape)
    return (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def disparity_search(fx: float, baseline_m: float, min_range_m: float) -> int:
    """Disparities the matcher searches (a multiple of 16): enough for ``min_range_m``."""
    return int(16 * math.ceil(fx * baseline_m / max(min_range_m, 1e-3) / 16))


def match(left: np.ndarray, right: np.ndarray, n_disp: int) -> np.ndarray:
    """Sub-pixel disparity (float32, pixels) of the left view; 0 where the matcher gave none."""
    sgbm = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=n_disp, blockSize=SGBM_BLOCK,
        P1=SGBM_P1 * SGBM_BLOCK**2, P2=SGBM_P2 * SGBM_BLOCK**2, disp12MaxDiff=1,
        preFilterCap=31, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    raw = sgbm.compute(left, right).astype(np.float32) / 16.0
    return np.where(raw > 0, raw, 0.0).astype(np.float32)


#: Pixels within this many of a crease or depth edge of the exact scene keep the matcher's own
#: disparity (its window straddles two surfaces there: the edge smear is the matcher's).
EDGE_GUARD_PX = SGBM_BLOCK // 2 + 1
#: Errors up to SMALL_PX are scaled; from GROSS_PX on (mismatches) kept; a linear blend between.
SMALL_PX, GROSS_PX = 0.5, 1.0


def surface_interior(depth: np.ndarray, normal: np.ndarray, guard_px: int = EDGE_GUARD_PX
                     ) -> np.ndarray:
    """Pixels (H, W) bool of a cast view at least ``guard_px`` from a crease (the surface
    normal changes), a depth jump (more than 5 % between neighbours) or a pixel without a hit."""
    hit = depth > 0
    edge = ~hit
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(1, None), slice(None, -1)
        za, zb = depth[tuple(a)], depth[tuple(b)]
        jump = np.abs(za - zb) > 0.05 * np.maximum(np.minimum(za, zb), 1e-6)
        crease = np.abs(normal[tuple(a)] - normal[tuple(b)]).sum(axis=-1) > 1e-3
        e = jump | crease
        edge[tuple(a)] |= e
        edge[tuple(b)] |= e
    k = 2 * guard_px + 1
    near = cv2.dilate(edge.astype(np.uint8), np.ones((k, k), np.uint8)) > 0
    return hit & ~near


def calibrate_subpixel(disp: np.ndarray, true_disp: np.ndarray, interior: np.ndarray,
                       target_px: float) -> np.ndarray:
    """The matcher's disparity (pixels, 0 = none) with its sub-pixel error on surface interiors
    scaled so that its robust spread (1.4826 x MAD of the errors below ``GROSS_PX``) is
    ``target_px``; errors of a pixel or more, and everything outside ``interior``, unchanged.

    The scaling keeps the error's pattern (its spatial correlation, the pull towards whole
    pixels) and shrinks its size: OpenCV's parabola sub-pixel step errs about three times as
    much as a D4xx's matcher does, and that alone would make every stereo render's surfaces
    rougher than real ones.
    """
    err = disp - true_disp
    use = interior & (disp > 0) & (true_disp > 0)
    small = use & (np.abs(err) < GROSS_PX)
    if small.sum() < 100:
        return disp
    e = err[small]
    sigma = 1.4826 * float(np.median(np.abs(e - np.median(e))))
    k = min(1.0, target_px / max(sigma, 1e-6))
    mag = np.abs(err)
    blend = np.clip((mag - SMALL_PX) / (GROSS_PX - SMALL_PX), 0.0, 1.0)
    scaled = np.sign(err) * ((1 - blend) * k * mag
                             + blend * (k * SMALL_PX + (mag - SMALL_PX)
                                        * (GROSS_PX - k * SMALL_PX) / (GROSS_PX - SMALL_PX)))
    scaled = np.where(mag >= GROSS_PX, err, scaled)
    return np.where(use, true_disp + scaled, disp).astype(np.float32)


def ir_intrinsics(colour: Intrinsics, hfov_deg: float) -> Intrinsics:
    """The IR imagers' pinhole: the colour image's size, a horizontal field of ``hfov_deg``,
    square pixels, centred."""
    f = colour.width / 2 / math.tan(math.radians(hfov_deg) / 2)
    return Intrinsics(f, f, (colour.width - 1) / 2, (colour.height - 1) / 2, colour.width,
                      colour.height)


def align_to_colour(depth_left: np.ndarray, ir: Intrinsics, colour: Intrinsics,
                    offset_m: float) -> np.ndarray:
    """Depth (z, metres) of the left IR camera -> the colour camera ``offset_m`` to its right
    (same orientation), as the SDK aligns it (:func:`register_depth`: the nearest point wins a
    colour pixel; colour pixels that no depth pixel reaches are 0, holes)."""
    colour_T_ir = np.eye(4)
    colour_T_ir[0, 3] = -offset_m
    return register_depth(depth_left, ir, colour, colour_T_ir)


def stereo_depth(scene: Scene) -> np.ndarray:
    """The colour camera's depth (H, W) float32 metres, 0 = hole, as an active-stereo sensor
    aligned to colour reports it."""
    cam, s = scene.camera, scene.sensor
    ir = ir_intrinsics(cam.intrinsics, s.ir_hfov_deg)
    R = cam.world_R_camera
    x_axis = R[:, 0]                                   # camera +x in W
    left_w = cam.position - s.rgb_offset_m * x_axis
    right_w = left_w + s.baseline_m * x_axis
    emitter_w = left_w + 0.5 * s.baseline_m * x_axis
    floor_z = 0.0 if scene.floor_plane else None
    rng = np.random.default_rng([scene.seed, 11])
    views, casts = [], []
    for pos in (left_w, right_w):
        hits = cast(ir.K, ir.width, ir.height, R, pos, list(scene.groups), floor_z=floor_z)
        views.append(_ir_image(scene, hits, ir, emitter_w, rng))
        casts.append(hits)
    n_disp = disparity_search(ir.fx, s.baseline_m, s.min_range_m)
    disp = match(views[0], views[1], n_disp)
    if not s.stereo_raw_subpixel:
        left = casts[0]
        with np.errstate(divide="ignore"):
            true_disp = np.where(left.depth > 0,
                                 ir.fx * s.baseline_m / np.maximum(left.depth, 1e-6), 0.0)
        disp = calibrate_subpixel(disp, true_disp, surface_interior(left.depth, left.normal),
                                  s.disparity_noise_px)
    with np.errstate(divide="ignore"):
        depth_left = np.where(disp > 0, ir.fx * s.baseline_m / np.maximum(disp, 1e-6), 0.0)
    depth = align_to_colour(depth_left, ir, cam.intrinsics, s.rgb_offset_m)
    depth[(depth > s.max_range_m) | (depth < s.min_range_m)] = 0.0
    return depth
