"""timeindex.search is np.searchsorted, found by a rate guess and a short slice."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.reports.analysis.timeindex import search


@st.composite
def columns(draw):
    n = draw(st.integers(1, 5000))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 31)))
    dt = np.full(n, 0.005)
    dt[0] = draw(st.sampled_from([0.0, 12.345, 1e5]))
    for _ in range(draw(st.integers(0, 5))):  # pauses and lost frames
        dt[draw(st.integers(0, n - 1))] += draw(st.sampled_from([0.01, 0.5, 30.0, 3600.0]))
    if draw(st.booleans()):  # jittered stamps
        dt[1:] += rng.uniform(0.0, 0.002, n - 1)
    if n > 1 and draw(st.booleans()):  # repeated stamps
        dt[rng.integers(1, n, size=max(1, n // 50))] = 0.0
    t = np.cumsum(dt)
    picks = t[rng.integers(0, n, size=20)]
    v = np.concatenate([picks, picks + 1e-9, picks - 0.0025, rng.uniform(t[0] - 5, t[-1] + 5, 20), [t[0], t[-1]]])
    return t, v


@settings(max_examples=150, deadline=None)
@given(columns(), st.sampled_from(["left", "right"]))
def test_search_is_searchsorted(case, side):
    t, v = case
    assert np.array_equal(search(t, v, side), np.searchsorted(t, v, side=side))


def test_a_strided_column_of_records():
    m = np.zeros((10_000, 6))
    m[:, 1] = np.arange(10_000) / 200.0
    v = np.array([-1.0, 0.0, 0.0025, 12.5, 49.995, 49.999, 80.0])
    for side in ("left", "right"):
        assert np.array_equal(search(m[:, 1], v, side), np.searchsorted(m[:, 1], v, side=side))
