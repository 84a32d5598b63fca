"""The serial IMU's time stamps (drivers/imu_stamps.py) over streams hypothesis makes: arrival
jitter, reads late and early, dropped frames, outlier and stepped device times, restarts.

A stream here is a device sampling at `rate` on the run's clock, T_k = T0 + k / rate, whose frame k
arrives at A_k >= T_k + L0 (L0 the line's least latency; arrivals in order, as on a serial line) and
is read by the first read at or after A_k. The stamp the driver should give is S_k = T_k + L0 (it
cannot know more: every frame was sampled before it arrived)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.drivers.imu_stamps import SLEW, Stamper

RATES = (100.0, 200.0, 1000.0)
MIN_SPACING = 0.25  # of a sample period: the least any two stamps are apart (imu_stamps.py)


def reads_of(arrivals, intervals, first_read):
    """The read times and, per read, the indices of the frames it returns (reads that return
    nothing are left out: the driver stamps nothing then)."""
    out, i, r, j = [], 0, first_read, 0
    n = len(arrivals)
    while i < n:
        k = i
        while k < n and arrivals[k] <= r:
            k += 1
        if k > i:
            out.append((r, list(range(i, k))))
            i = k
        r += intervals[j % len(intervals)]
        j += 1
    return out


def run(stamper, seq, t_field, reads):
    """Stamps of every frame, in order, and per frame the index of the read that returned it."""
    seq = np.asarray(seq, dtype=np.int64)
    t_field = np.asarray(t_field, dtype=float)
    stamps, read_of = [], []
    for j, (r, idx) in enumerate(reads):
        stamps.append(stamper.stamp(seq[idx], t_field[idx], r))
        read_of += [j] * len(idx)
    return np.concatenate(stamps), np.array(read_of)


jitter = st.one_of(st.just(0.0), st.just(0.0), st.floats(0.0, 0.05), st.floats(0.25, 0.4))
read_interval = st.one_of(st.just(0.01), st.floats(0.0005, 0.06), st.just(0.3))


@st.composite
def honest_stream(draw):
    """(rate, seq, device t fields, true stamps S_k, true outliers, arrivals, reads) of a device
    whose clock keeps its rate, with isolated outlier t fields or runs of two (the input then tells
    an outlier from a stepped clock: an outlier disagrees with the frames on both sides of it)."""
    rate = draw(st.sampled_from(RATES))
    p = 1.0 / rate
    n = draw(st.integers(5, 120))
    seq0 = draw(st.integers(0, 10**9))
    gaps = draw(st.lists(st.one_of(st.just(1), st.just(1), st.just(1), st.integers(2, 40)), min_size=n, max_size=n))
    seq = seq0 + np.cumsum(gaps) - gaps[0]
    T0 = draw(st.floats(0.0, 1e4))
    device0 = draw(st.floats(-1e5, 1e5))  # the device's own clock at seq0
    L0 = draw(st.floats(1e-4, 0.02))
    T = T0 + (seq - seq0) * p
    t_true = np.round(device0 + (seq - seq0) * p, 6)  # the ascii t field has 6 decimals
    kinds = draw(st.lists(st.sampled_from(["ok"] * 8 + ["lag", "ahead", "wild"]), min_size=n, max_size=n))
    t_field = t_true.copy()
    outlier = np.zeros(n, bool)
    run_len = 0
    for k in range(1, n):  # the first frame is the reference: nothing before it can tell it is wrong
        if kinds[k] == "ok" or run_len == 2:
            run_len = 0
            continue
        run_len += 1
        outlier[k] = True
        if kinds[k] == "lag":
            t_field[k] = t_true[k] - draw(st.integers(1, 5)) * p
        elif kinds[k] == "ahead":  # too far ahead to be a pause: after its own arrival
            t_field[k] = t_true[k] + draw(st.floats(100.0, 1e9))
        else:  # (not 0.0: that may lie ahead of the truth by less than the read was late, as a pause would)
            t_field[k] = draw(st.sampled_from([1e6, -1e6, 1e308, -1e308]))
    j = draw(st.lists(jitter, min_size=n, max_size=n))
    arrivals = np.maximum.accumulate(T + L0 + np.array(j))
    intervals = draw(st.lists(read_interval, min_size=1, max_size=20))
    reads = reads_of(arrivals, intervals, arrivals[0] + draw(st.floats(0.0, 0.02)))
    return rate, seq, t_field, T + L0, outlier, reads


@settings(max_examples=300, deadline=None)
@given(honest_stream(), st.sampled_from(["ascii", "binary"]))
def test_stamps_increase_and_stay_between_the_truth_and_the_latest_read(stream, fmt):
    rate, seq, t_field, truth, outlier, reads = stream
    p = 1.0 / rate
    if fmt == "binary":  # its device time is sequence / rate: no t field, no outlier
        t_field, outlier = seq / rate, np.zeros(len(seq), bool)
    stamper = Stamper(rate, fmt)
    stamps, read_of = run(stamper, seq, t_field, reads)
    d = np.diff(stamps)
    assert np.all(d >= MIN_SPACING * p - 1e-9), (np.flatnonzero(d < MIN_SPACING * p - 1e-9)[:5], d.min())
    # Never before the sample could have arrived, and never later than the worst read's latency so
    # far says: the read that returned the newest frame latest after that frame's arrival bound.
    last = np.array([idx[-1] for _, idx in reads])
    excess = np.array([r for r, _ in reads]) - truth[last]
    worst = np.maximum.accumulate(excess)[read_of]
    tol = 2e-6 + 1e-12 * np.abs(truth).max()  # the t field's 1 us, and float64 at T0 + ...
    err = stamps - truth
    assert np.all(err >= -tol), (np.flatnonzero(err < -tol)[:5], err.min())
    assert np.all(err <= worst + tol), (np.flatnonzero(err > worst + tol)[:5], (err - worst).max())
    assert stamper.bad_time == int(outlier.sum())


@st.composite
def any_stream(draw):
    """(rate, seq, t fields, reads) with whatever a device may send: steps of its clock, restarts of
    its sequence, runs of wrong t fields of any length, t fields a little ahead or behind."""
    rate = draw(st.sampled_from(RATES))
    p = 1.0 / rate
    n = draw(st.integers(2, 120))
    seq, t = [], []
    s, dev = draw(st.integers(0, 10**6)), draw(st.floats(-1e4, 1e4))
    for _ in range(n):
        what = draw(st.sampled_from(["next"] * 6 + ["gap", "step", "restart", "odd", "wild"]))
        if what == "gap":
            s += draw(st.integers(2, 50))
        elif what == "restart":
            s = draw(st.integers(0, 10))
        else:
            s += 1
        if what == "step":
            dev += draw(st.floats(-2.0, 2.0))
        if what == "restart":
            dev = draw(st.floats(-1e4, 1e4))
        base = round(dev + s * p, 6)
        if what == "odd":
            t.append(base + draw(st.floats(-0.05, 0.05)))
        elif what == "wild":
            t.append(draw(st.sampled_from([1e6, -1e6, 1e308, -1e308, 0.0])))
        else:
            t.append(base)
        seq.append(s)
    arrival0 = draw(st.floats(0.0, 1e4))
    j = draw(st.lists(jitter, min_size=n, max_size=n))
    arrivals = np.maximum.accumulate(arrival0 + np.arange(n) * p + np.array(j))
    intervals = draw(st.lists(read_interval, min_size=1, max_size=20))
    return rate, seq, t, reads_of(arrivals, intervals, arrivals[0])


@settings(max_examples=300, deadline=None)
@given(any_stream())
def test_stamps_strictly_increase_whatever_the_device_sends(stream):
    rate, seq, t_field, reads = stream
    stamps, _ = run(Stamper(rate, "ascii"), seq, t_field, reads)
    assert np.all(np.isfinite(stamps))
    d = np.diff(stamps)
    assert np.all(d >= MIN_SPACING / rate - 1e-9), (np.flatnonzero(d < MIN_SPACING / rate - 1e-9)[:5], d.min())


@pytest.mark.parametrize("fmt", ["ascii", "ascii-gyro"])
def test_two_frames_whose_t_lags_a_period_are_outliers_not_a_clock_step(fmt):
    """Issue 23, item 12: frames 2806 and 2807 came with t one period behind, in one read; 2807 got
    2806's stamp. Both are outliers (the frames on either side agree with each other): each is
    stamped from its sequence number, 5 ms after the one before."""
    p = 1 / 200
    seq = np.arange(2790, 2830)
    t = seq * p
    t[(seq == 2806) | (seq == 2807)] -= p
    stamper = Stamper(200.0, fmt)  # the gyro variant's lines carry the same time field
    stamps = np.concatenate([stamper.stamp(seq[i:i + 4], t[i:i + 4], 100.0 + (i + 4) * p)
                             for i in range(0, len(seq), 4)])
    np.testing.assert_allclose(np.diff(stamps), p, atol=1e-9)
    assert stamper.bad_time == 2


def test_a_clock_that_steps_restarts_the_offset_from_the_new_frames():
    """Three frames in a row that agree with each other and not with the reference: the device's
    clock stepped (here back by 1 s, sequence gapless). The stamps go on a period apart, the new
    base's offset taken from its own arrivals; nothing is counted as an outlier after the step."""
    p = 1 / 200
    seq = np.arange(0, 60)
    t = seq * p - np.where(seq >= 30, 1.0, 0.0)
    stamper = Stamper(200.0, "ascii")
    stamps = np.concatenate([stamper.stamp(seq[i:i + 2], t[i:i + 2], 50.0 + (i + 1) * p)
                             for i in range(0, len(seq), 2)])
    d = np.diff(stamps)
    assert np.all(d >= (1 - SLEW) * p - 1e-9) and np.all(d <= p + 1e-9), d
    assert abs(stamps[-1] - (50.0 + 59 * p)) < 1e-9  # on the arrivals again
    assert stamper.bad_time == 2  # the step's first two frames, stamped from their sequence numbers
