"""The procedural textures' value noise: the lattice hash at lattice points, smooth between."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.data.synth.textures import _hash, fbm, value_noise


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.integers(-50, 50), st.integers(-50, 50), st.integers(-50, 50)),
                min_size=1, max_size=20), st.integers(0, 10_000))
def test_noise_at_lattice_points_is_the_lattice_hash(corners, seed):
    ijk = np.array(corners, dtype=np.int64)
    scale = 0.25
    got = value_noise(ijk * scale, scale, seed)
    u = ijk.astype(np.uint32)
    want = _hash(u[:, 0], u[:, 1], u[:, 2], seed).astype(np.float64)
    np.testing.assert_array_equal(got, want)


def test_noise_is_smooth_and_in_range():
    rng = np.random.default_rng(0)
    p = rng.uniform(-3, 3, (2000, 3))
    v = value_noise(p, 0.3, 5)
    assert v.min() >= 0.0 and v.max() <= 1.0 and v.std() > 0.05
    # A millimetre away the value hardly moves (features are 0.3 m across).
    step = value_noise(p + 0.001, 0.3, 5) - v
    assert np.abs(step).max() < 0.05
    f = fbm(p, 0.3, 5)
    assert f.min() >= 0.0 and f.max() <= 1.0
