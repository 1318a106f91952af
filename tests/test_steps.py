"""The regular step model over ordered nosings: gaps, outliers, direction of the rise."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.steps import fit_step_model

RUN, RISE = (0.18, 0.45), (0.08, 0.25)


def _fit(s, h, tol=0.04):
    s, h = np.asarray(s, float), np.asarray(h, float)
    se = np.full(len(s), 1e-3)
    return fit_step_model(s, h, se, se, RUN, RISE, tol)


@settings(max_examples=150, deadline=None)
@given(st.floats(0.13, 0.20), st.floats(0.23, 0.35), st.integers(3, 10), st.sampled_from([1, -1]),
       st.floats(0.5, 5.0), st.integers(0, 10_000))
def test_regular_flight_with_a_missing_nosing_and_an_outlier(rise, run, n, sign, s0, seed):
    rng = np.random.default_rng(seed)
    idx = np.arange(n)
    if n > 3:
        idx = np.delete(idx, rng.integers(1, n - 1))          # one nosing not detected
    s = s0 + idx * run + rng.normal(0, 0.003, len(idx))
    h = sign * idx * rise + rng.normal(0, 0.003, len(idx))
    s = np.append(s, s0 + 0.4 * run)                          # a stray line between two steps
    h = np.append(h, sign * 0.55 * rise)
    m = _fit(s, h)
    assert m is not None
    assert len(m.members) == len(idx)
    assert abs(m.run_m - run) < 0.01 and abs(abs(m.rise_m) - rise) < 0.01
    assert np.sign(m.rise_m) == sign
    assert m.n_steps == n if n > 3 else m.n_steps == len(idx)
    assert 0 < m.rise_se < 0.01 and 0 < m.run_se < 0.01


def test_inconsistent_lines_give_no_model():
    # Lines at random heights and distances: no pair gives a rise and run in range.
    assert _fit([1.0, 1.05], [0.0, 0.5]) is None
    assert _fit([1.0], [0.0]) is None


def test_two_nosings_still_get_an_error():
    m = _fit([2.0, 2.3], [0.17, 0.34])
    assert m is not None and m.rise_se > 0 and m.run_se > 0
