"""The fast estimators of reports/analysis/stats.py against the straightforward ones they replace.

`window_sems` computes blocking (Flyvbjerg–Petersen levels, Jonsson's stopping rule) and the AR(1)
standard error from one pass of sums per level over many rows at once; `blocking_sem_columns` and
`ar1_sem_columns` (tests/stats_reference.py) are the reference: they re-centre the block means at every level and compute each
sum again. In exact arithmetic the two are the same function; in float64 they differ by rounding.

The tolerance, and why it is not looser: both start from the same rows centred once, so what differs
is the order of a few sums of squares and lag products of well-conditioned (centred) numbers. Their
relative rounding error is a few units of 2^-52 times log2(n) (numpy's pairwise sums) and the
single-pass variance formula adds a factor of at most 1 + m·mean²/Σ(z − mean)², which stays O(1)
because the rows are centred. (Both are fed the rows centred once, as the analysis feeds them: on raw
rows far from zero the reference AR(1) keeps the rounding residue δ of its single centring in its lag
product, a relative error of order 2^-52·|offset|/σ, 2e-7 for an offset 10^9 σ; that is the
reference's own rounding, which the one-pass sums remove.) 1e-9 relative leaves a margin of ~10^5 over that, and is far below
any difference that would matter (a blocking level chosen differently changes σ by tens of per cent).
A window whose samples are all equal has σ = 0 by definition in the fast path; the reference computes
it from the rounding residue of its own centring, at most a few ulps of the data — that is the only
absolute tolerance (`ulps` below), and it is applied to those windows alone.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from stats_reference import ar1_sem_columns, blocking_sem, blocking_sem_columns

from tiltlab.reports.analysis.stats import window_sems

RTOL = 1e-9


def series(kind: str, n: int, seed: int, offset: float, scale: float, phi: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = rng.normal(size=n)
    if kind == "white":
        x = e
    elif kind == "ar1":  # filtered noise: blocking moves up a few levels
        x = np.empty(n)
        acc = 0.0
        for i in range(n):
            acc = phi * acc + e[i]
            x[i] = acc
    elif kind == "walk":  # NaN-free random walk: strongly correlated, the AR(1) floor takes over
        x = np.cumsum(e)
    elif kind == "quantised":  # an IMU's counts: few distinct values, many ties
        x = np.round(e * 2.0) / 2.0
    elif kind == "drift":
        x = e + np.linspace(0.0, 30.0, n)
    else:  # constant
        x = np.zeros(n)
    return offset + scale * x


kinds = st.sampled_from(["white", "ar1", "walk", "quantised", "drift", "constant"])
# tiny and odd lengths (below min_blocks = 8, around powers of two), and a few thousand samples
lengths = st.one_of(st.integers(1, 40), st.integers(41, 600), st.sampled_from([255, 256, 257, 1023, 1025, 4001]))
offsets = st.sampled_from([0.0, 1.0, -0.99999, 0.0025, 123.456])
scales = st.sampled_from([1e-9, 1e-6, 1e-3, 1.0, 50.0])


@st.composite
def windows(draw):
    n = draw(lengths)
    rows = draw(st.integers(1, 4))
    out = np.empty((rows, n))
    for r in range(rows):
        out[r] = series(draw(kinds), n, draw(st.integers(0, 2 ** 31)), draw(offsets), draw(scales),
                        draw(st.sampled_from([0.0, 0.5, 0.9, 0.99])))
    return out


def close(fast: np.ndarray, ref: np.ndarray) -> bool:
    both_nan = np.isnan(fast) & np.isnan(ref)
    with np.errstate(invalid="ignore"):
        ok = np.abs(fast - ref) <= RTOL * np.abs(ref)
    return bool(np.all(both_nan | ok))


def ulps(x: np.ndarray) -> np.ndarray:
    """Per row: a few ulps of the data, the rounding residue of centring a constant row."""
    return 8.0 * np.finfo(np.float64).eps * np.max(np.abs(x), axis=1)


@settings(max_examples=300, deadline=None)
@given(windows())
def test_one_pass_sums_equal_the_reference_estimators(x):
    # Fed as the analysis feeds them (reports/analysis/measurements.py): rows centred once by the window's mean.
    y = x - x.mean(axis=1, keepdims=True)
    sem, block, ar_sem, n_eff = window_sems(y.copy(), centred=True)
    ref_sem, ref_block = blocking_sem_columns(y, rows=True)
    ref_ar, ref_neff = ar1_sem_columns(y, rows=True)
    const = np.ptp(y, axis=1) == 0.0
    live = ~const
    assert close(sem[live], ref_sem[live])
    assert np.array_equal(block[live], ref_block[live])
    assert close(ar_sem[live], ref_ar[live])
    assert close(n_eff[live], ref_neff[live])
    if const.any() and x.shape[1] >= 2:
        assert np.all(sem[const] == 0.0) and np.all(block[const] == 1)
        assert np.all(ref_sem[const] <= ulps(x)[const])
        if x.shape[1] >= 3:
            assert np.all(ar_sem[const] == 0.0) and np.all(ref_ar[const] <= ulps(x)[const])


@settings(max_examples=60, deadline=None)
@given(windows())
def test_rows_are_independent_of_the_batch_they_are_in(x):
    """Stacking windows into one array must not mix them: each row alone gives the batch's numbers."""
    batch = window_sems(x)
    for r in range(x.shape[0]):
        alone = window_sems(x[r : r + 1])
        for b, a in zip(batch, alone):
            assert np.array_equal(b[r : r + 1], a, equal_nan=True)


def test_centred_input_is_used_as_given():
    rng = np.random.default_rng(5)
    x = 1.0 + 1e-6 * np.cumsum(rng.normal(size=(3, 3001)), axis=1)
    y = x - x.mean(axis=1, keepdims=True)
    a = window_sems(x)
    b = window_sems(y.copy(), centred=True)
    for u, v in zip(a, b):
        assert np.array_equal(u, v)


def test_short_windows():
    """Below two samples there is no error estimate, below three no AR(1) fit; below min_blocks the
    blocking estimate is the plain s/sqrt(n)."""
    sem, block, ar_sem, n_eff = window_sems(np.array([[1.0]]))
    assert math.isnan(sem[0]) and block[0] == 0 and math.isnan(ar_sem[0])
    sem, block, ar_sem, _ = window_sems(np.array([[1.0, 3.0]]))
    assert sem[0] == 1.0 and block[0] == 1 and math.isnan(ar_sem[0])
    x = np.array([[0.0, 2.0, 1.0, 5.0, 4.0]])
    sem, block, _, _ = window_sems(x)
    assert math.isclose(sem[0], np.std(x, ddof=1) / math.sqrt(5), rel_tol=1e-12) and block[0] == 1
    assert math.isclose(sem[0], blocking_sem(x[0])[0], rel_tol=1e-12)


def test_a_level_of_equal_block_means_has_no_variance():
    """A quantised output that changes once: at the deepest level the changed sample is in the
    dropped odd block and all block means are equal. Their variance is zero, not the rounding residue
    of re-centring them (~1e-46 against 1e-12 at level 0), which as γ/s² counted as a strong lag-1
    correlation and chose a deeper level in one implementation and not in another."""
    for pos in (80, 81, 82, 83):
        x = np.full(84, 0.5)
        x[pos] = 0.49999
        one = blocking_sem(x)
        cols = blocking_sem_columns(x[:, None])
        fast = window_sems((x - x.mean())[None, :], centred=True)
        assert one[1] == cols[1][0] == fast[1][0] == 1
        assert math.isclose(cols[0][0], one[0], rel_tol=1e-12) and math.isclose(fast[0][0], one[0], rel_tol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e-3, 1e-3, allow_nan=False, allow_subnormal=False), min_size=2, max_size=12))
def test_group_means_are_numpys(xs):
    """analysis._mean and _std1 (the repeat groups' summaries without numpy's per-call cost) give
    np.mean and np.std(ddof=1) bit for bit."""
    from tiltlab.reports.analysis.measurements import _mean, _std1

    assert _mean(xs) == float(np.mean(xs))
    assert _std1(xs) == float(np.std(xs, ddof=1))
