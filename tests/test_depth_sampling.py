"""Depth along a segment: holes and flying pixels at a depth edge do not move it."""

import numpy as np

from stairloc.inference.geometry.depth import (
    DepthSamplingConfig,
    sample_segment_depth,
    sample_segments_depth,
)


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


def _two_treads(gap: int) -> np.ndarray:
    # Far nosings of a descending flight, ``gap`` px apart in the image: the nosing on row 100
    # (2.3 m) stands in front of the next tread down (2.6 m, above it) and behind the nearer
    # nosing's tread (2.0 m, from row 100 + gap down).
    d = np.full((200, 300), 2.6, np.float32)
    d[100:] = 2.3
    d[100 + gap:] = 2.0
    return d


STOP = DepthSamplingConfig(stop_at_jump=True)


def _segments_apart(gap: int) -> np.ndarray:
    return np.array([[20.0, 100.0, 280.0, 100.0], [20.0, 100.0 + gap, 280.0, 100.0 + gap]])


def test_a_window_stops_at_the_next_depth_jump():
    # 5 px apart: the window below the far nosing (2..6 px) stops where the nearer tread
    # begins and reads its own riser's 2.3 m; without the stop (the default) that side reads
    # both and is undecided, so the far nosing gets no depth.
    far, near = sample_segments_depth(_two_treads(5), _segments_apart(5), STOP)
    assert len(far[1]) == 261 and np.allclose(far[1], 2.3, atol=1e-6)
    assert np.allclose(near[1], 2.0, atol=1e-6)
    assert len(sample_segments_depth(_two_treads(5), _segments_apart(5))[0][1]) == 0
    # 3 px apart: 1 px of its own surface is too little to measure, so no depth rather than
    # the nearer tread's 2.0 m, which it reads without the stop.
    far, near = sample_segments_depth(_two_treads(3), _segments_apart(3), STOP)
    assert len(far[1]) == 0 and np.allclose(near[1], 2.0, atol=1e-6)
    free = sample_segments_depth(_two_treads(3), _segments_apart(3))[0][1]
    assert len(free) == 261 and np.allclose(free, 2.0, atol=1e-6)


def test_a_tread_seen_at_a_grazing_angle_is_no_jump():
    # A floor 0.7 m below a level camera (f 300): depth changes by 1-6 cm a row at 2.5-4 m,
    # more than a depth jump's 4 cm, but no more than its own typical change.
    v = np.arange(200, dtype=np.float64)[:, None] + np.zeros((1, 300))
    z = np.where(v > 110, 300.0 * 0.7 / np.maximum(v - 100.0, 1e-9), 8.0).astype(np.float32)
    _, got = sample_segment_depth(z, np.array([20.0, 160.0, 280.0, 160.0]), STOP)
    assert len(got) == 261
    np.testing.assert_allclose(got, 300.0 * 0.7 / 60.0, rtol=0.01)


def _smeared_riser(rng: np.random.Generator) -> np.ndarray:
    """A riser 2.0 m away below row 100 in front of a tread at 2.3 m above it; the three rows
    below the edge smeared towards the far depth by an amount that changes along the edge (a
    stereo matcher's window), and 3 mm of noise everywhere."""
    depth = np.where(np.arange(200)[:, None] < 100, 2.3, 2.0) * np.ones((1, 200))
    share = 0.5 + 0.4 * np.sin(np.arange(200) / 9.0)
    for k, row in enumerate((100, 101, 102)):
        depth[row] = 2.0 + 0.15 * share * (1.0 - k / 3.0)
    return depth + rng.normal(0.0, 0.003, depth.shape)


def test_the_surface_beside_a_smeared_edge_gives_its_depth():
    depth = _smeared_riser(np.random.default_rng(4))
    seg = np.array([30.0, 99.5, 170.0, 99.5])
    _, at_edge = sample_segment_depth(depth, seg, DepthSamplingConfig(surface_band_px=(0, 0)))
    _, surface = sample_segment_depth(depth, seg, DepthSamplingConfig(surface_band_px=(4, 12)))
    # Read beside the edge, the smear moves the depth along the nosing by centimetres ...
    assert np.ptp(at_edge) > 0.03
    # ... the riser fitted as one plane 4-12 px away does not.
    assert len(surface) == len(at_edge)
    assert np.abs(surface - 2.0).max() < 0.005 and np.std(surface) < 0.002


def test_the_surface_is_not_taken_where_it_disagrees_with_the_edge():
    depth = _smeared_riser(np.random.default_rng(5))
    # From 4 px below the edge on, another surface, bending away from the camera (a crease).
    depth[104:] = 2.0 + 0.04 * (np.arange(104, 200)[:, None] - 103)
    seg = np.array([30.0, 99.5, 170.0, 99.5])
    _, at_edge = sample_segment_depth(depth, seg, DepthSamplingConfig(surface_band_px=(0, 0)))
    _, surface = sample_segment_depth(depth, seg, DepthSamplingConfig(surface_band_px=(4, 12)))
    assert np.array_equal(at_edge, surface)


def test_a_band_across_a_crease_is_no_surface():
    # A riser 8 px high below the edge, then (from row 108) a tread coming towards the camera:
    # the band 4-12 px below the edge holds both, so no plane stands in for the edge's samples
    # (which, 2-6 px away, lie on the riser and its smeared edge).
    depth = np.where(np.arange(200)[:, None] < 100, 2.3, 2.0) * np.ones((1, 200))
    rows = np.arange(108, 200)[:, None]
    depth[108:] = 2.0 - 0.01 * (rows - 107)
    share = 0.5 + 0.4 * np.sin(np.arange(200) / 9.0)              # a smeared edge
    for k, row in enumerate((100, 101, 102, 103)):
        depth[row] += 0.3 * share * (1.0 - k / 4.0)
    seg = np.array([30.0, 99.5, 170.0, 99.5])
    _, at_edge = sample_segment_depth(depth, seg, DepthSamplingConfig(surface_band_px=(0, 0)))
    _, surface = sample_segment_depth(depth, seg, DepthSamplingConfig(surface_band_px=(4, 12)))
    assert np.abs(at_edge - 2.0).max() > 0.005
    assert np.array_equal(at_edge, surface)
    # On the riser alone (the band 4-7 px away) the plane is taken.
    _, near = sample_segment_depth(depth, seg, DepthSamplingConfig(surface_band_px=(4, 7)))
    assert np.abs(near - 2.0).max() < 1e-6


def test_samples_past_the_surfaces_side_keep_their_own_depth():
    # The segment runs 10 px past the riser's side onto a wall 2.6 m away: those samples keep
    # the wall's depth (for the line fit to leave out), the rest take the riser's plane.
    depth = _smeared_riser(np.random.default_rng(6))
    depth[95:, 160:] = 2.6 + np.random.default_rng(7).normal(0.0, 0.003, (105, 40))
    seg = np.array([30.0, 99.5, 170.0, 99.5])
    pix, z = sample_segment_depth(depth, seg, DepthSamplingConfig(surface_band_px=(4, 12)))
    on_riser = pix[:, 0] < 155
    assert np.abs(z[on_riser] - 2.0).max() < 0.005
    assert (np.abs(z[pix[:, 0] > 162] - 2.6) < 0.02).all()
