"""RANSAC of the parallel majority in the image, and joining of collinear pieces."""

import itertools
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.parallel import (
    merge_collinear,
    ransac_parallel_angle,
    ransac_vanishing_point,
    select_parallel,
)


def _segments_through(vp, n, rng, length=80.0):
    """n segments whose lines pass through the image point vp."""
    out = []
    for _ in range(n):
        mid = rng.uniform([50, 200], [590, 460])
        d = (vp - mid) / np.linalg.norm(vp - mid)
        out.append(np.concatenate([mid - d * length / 2, mid + d * length / 2]))
    return np.array(out)


@settings(max_examples=60, deadline=None)
@given(st.floats(-30, 30), st.integers(5, 12), st.integers(0, 4), st.integers(0, 10_000))
def test_angle_ransac_keeps_parallel_majority(angle_deg, n_parallel, n_outliers, seed):
    rng = np.random.default_rng(seed)
    a = math.radians(angle_deg)
    d = np.array([math.cos(a), math.sin(a)])
    mids = rng.uniform([100, 100], [540, 380], (n_parallel, 2))
    par = np.hstack([mids - 40 * d, mids + 40 * d])
    out_ang = a + np.radians(rng.uniform(20, 160, n_outliers))
    od = np.column_stack([np.cos(out_ang), np.sin(out_ang)])
    omids = rng.uniform([100, 100], [540, 380], (n_outliers, 2))
    outl = np.hstack([omids - 30 * od, omids + 30 * od])
    keep = ransac_parallel_angle(np.vstack([par, outl]), math.radians(2.0))
    assert keep[:n_parallel].all() and not keep[n_parallel:].any()


def test_vanishing_point_keeps_converging_nosings_that_one_angle_cannot():
    # Nosings of a staircase seen obliquely meet at a finite vanishing point far to the right;
    # their angles spread over ~12 deg, more than the angle model's tolerance.
    rng = np.random.default_rng(3)
    vp = np.array([1500.0, 240.0])
    nosings = []
    for v in np.linspace(250, 470, 8):
        mid = np.array([300.0, v])
        d = (vp - mid) / np.linalg.norm(vp - mid)
        nosings.append(np.concatenate([mid - 120 * d, mid + 120 * d]))
    nosings = np.array(nosings)
    clutter = _segments_through(np.array([320.0, -2000.0]), 4, rng, 60)   # near-vertical posts
    segs = np.vstack([nosings, clutter])
    vp_keep = ransac_vanishing_point(segs, math.radians(1.0))
    assert vp_keep[:8].all() and not vp_keep[8:].any()
    angle_keep = ransac_parallel_angle(segs, math.radians(1.0))
    assert angle_keep[:8].sum() < 8


def test_select_parallel_rejects_unknown_method():
    try:
        select_parallel(np.zeros((2, 4)), "hough", 2.0)
    except ValueError as exc:
        assert "hough" in str(exc)
    else:
        raise AssertionError("expected a ValueError")


def test_merge_collinear_joins_pieces_and_keeps_others():
    pieces = np.array([[100, 200, 180, 201], [185, 201.2, 300, 203], [305, 203.1, 320, 203.2],
                       [100, 250, 300, 250], [100, 300, 150, 340]], dtype=float)
    merged, label = merge_collinear(pieces)
    assert len(merged) == 3
    assert label[0] == label[1] == label[2] != label[3] != label[4]
    joined = merged[label[0]]
    assert abs(min(joined[0], joined[2]) - 100) < 0.5 and abs(max(joined[0], joined[2]) - 320) < 0.5
    # A parallel line 50 px away is not joined, however long.
    assert np.allclose(sorted(merged[label[3]][[0, 2]]), [100, 300])


@settings(max_examples=80, deadline=None)
@given(st.floats(-80, 80), st.integers(2, 7), st.integers(1, 4), st.integers(0, 10_000))
def test_merge_collinear_rejoins_lines_cut_into_pieces(angle_deg, n_pieces, n_lines, seed):
    """Each of ``n_lines`` parallel lines 30 px apart, cut into pieces with gaps of up to 8 px
    (in shuffled order), comes back as one segment over its pieces' whole extent; no piece joins
    another line."""
    rng = np.random.default_rng(seed)
    d = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])
    normal = np.array([-d[1], d[0]])
    pieces, owner, span = [], [], {}
    for line in range(n_lines):
        origin = np.array([320.0, 240.0]) + 30.0 * (line - n_lines / 2) * normal
        cuts = np.sort(rng.uniform(0, 200, n_pieces - 1))
        bounds = np.concatenate(([0.0], cuts, [200.0]))
        for lo, hi in itertools.pairwise(bounds):
            gap = rng.uniform(0, 8) if hi - lo > 12 else 0.0
            a, b = lo + gap / 2 if lo > 0 else lo, hi - gap / 2 if hi < 200 else hi
            if b - a < 1.0:
                continue
            pieces.append(np.concatenate([origin + a * d, origin + b * d]))
            owner.append(line)
            lo_hi = span.get(line, (a, b))
            span[line] = (min(lo_hi[0], a), max(lo_hi[1], b))
    perm = rng.permutation(len(pieces))
    merged, label = merge_collinear(np.array(pieces)[perm])
    owner = np.array(owner)[perm]
    assert len(merged) == len(span)
    for line, (a, b) in span.items():
        labels = set(label[owner == line].tolist())
        assert len(labels) == 1
        seg = merged[labels.pop()]
        assert abs(float(np.hypot(*(seg[2:] - seg[:2]))) - (b - a)) < 1e-6


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 120), spread=st.sampled_from([0.01, 0.3, 3.2]),
       max_tol_deg=st.floats(0.1, 30.0))
def test_pairs_of_similar_angles_are_every_pair_a_brute_force_comparison_finds(seed, n, spread,
                                                                              max_tol_deg):
    # merge_collinear's pairs come from sorted angles, not from every pair: the same pairs, in
    # the same order (the joining's result depends on it), angles wrapping at pi included.
    from stairloc.inference.geometry.parallel import _similar_angles, axial_difference

    rng = np.random.default_rng(seed)
    ang = rng.normal(rng.uniform(-math.pi, math.pi), spread, n)
    tol = rng.uniform(0.0, math.radians(max_tol_deg), n)
    ii, jj = _similar_angles(ang, tol)
    want_i, want_j = np.nonzero(axial_difference(ang[None, :], ang[:, None]) <= tol[None, :])
    np.testing.assert_array_equal(ii, want_i)
    np.testing.assert_array_equal(jj, want_j)
