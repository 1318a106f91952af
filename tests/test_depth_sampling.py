"""Depth along a segment: holes and flying pixels at a depth edge do not move it."""

import numpy as np

from stairloc.inference.geometry.depth import DepthSamplingConfig, sample_segment_depth


def _edge_image():
    # A nosing 2 m away in front of a riser 2.3 m away; the edge runs along row 100.
    d = np.full((200, 300), 2.3, np.float32)
    d[100:] = 2.0
    return d


def test_near_side_is_taken_at_a_depth_edge():
    _, z = sample_segment_depth(_edge_image(), np.array([20.0, 100.0, 280.0, 100.0]))
    assert len(z) == 261
    np.testing.assert_allclose(z, 2.0, atol=1e-6)


def test_flying_pixels_and_holes_do_not_move_the_depth():
    rng = np.random.default_rng(0)
    d = _edge_image()
    # Flying pixels: the two rows at the edge, each pixel with probability 1/2.
    fly = rng.random((2, 300)) < 0.5
    d[99:101] = np.where(fly, rng.uniform(2.0, 2.3, (2, 300)), d[99:101])
    holes = rng.random(d.shape) < 0.3
    d[holes] = 0.0
    d[5:20, :] = np.nan                                   # and NaN, far from the edge
    _, z = sample_segment_depth(d, np.array([20.0, 100.0, 280.0, 100.0]))
    assert len(z) > 0.6 * 261                      # 30% holes: most samples still measured
    assert np.median(np.abs(z - 2.0)) < 0.005
    assert np.percentile(np.abs(z - 2.0), 95) < 0.03     # the far side is never taken


def test_out_of_range_is_a_hole():
    d = np.full((50, 50), 12.0, np.float32)
    _, z = sample_segment_depth(d, np.array([5.0, 25.0, 45.0, 25.0]),
                                 DepthSamplingConfig(max_range_m=10.0))
    assert len(z) == 0


def _grazing_floor():
    """A floor seen at a grazing angle below row 100: inverse depth linear in the row, 4 m at
    the edge, 3.4 cm deeper per row just above it."""
    rows = np.arange(200, dtype=np.float64)[:, None]
    inv = 0.25 + 0.002 * (rows - 100)
    return np.broadcast_to(1.0 / inv, (200, 300)).astype(np.float32).copy()


def test_crease_takes_the_surface_facing_the_camera():
    # Riser (constant 4 m, above) meets a grazing tread (below): continuous depth; the flatter
    # side gives the edge.
    d = _grazing_floor()
    d[:100] = 4.0
    _, z = sample_segment_depth(d, np.array([20.0, 100.0, 280.0, 100.0]))
    np.testing.assert_allclose(z, 4.0, rtol=1e-4)


def test_grazing_near_side_is_extrapolated_to_a_brink_without_snapping():
    # Without snapping the segment's own row is taken as the edge: the floor's depth there.
    d = _grazing_floor()
    d[:100] = 7.0
    _, z = sample_segment_depth(d, np.array([20.0, 100.0, 280.0, 100.0]))
    np.testing.assert_allclose(z, 4.0, rtol=3e-3)


def test_grazing_near_side_is_extrapolated_to_a_brink():
    # A brink: the grazing floor ends between rows 99 and 100 (v = 99.5), the far side is 3 m
    # farther. The segment is given a pixel off, on row 101; the samples move onto the depth
    # edge and the floor is extrapolated to it: 1 / (0.25 - 0.5 * 0.002) m.
    d = _grazing_floor()
    d[:100] = 7.0
    px, z = sample_segment_depth(d, np.array([20.0, 101.0, 280.0, 101.0]),
                                 DepthSamplingConfig(snap_px=3))
    np.testing.assert_allclose(px[:, 1], 99.5)
    np.testing.assert_allclose(z, 1.0 / 0.249, rtol=1e-3)
