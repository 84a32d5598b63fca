"""Analysis of run folders synthesised from numpy (tiltlab.testing.synthetic_runs): known increments, white and
correlated noise, a settling transient between the windows, missing samples — and the paper's
Tables 3–5 through the same per-axis step."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from stats_reference import blocking_sem, blocking_sem_columns, window_missing

from tiltlab.reports.analysis import measurements as A
from tiltlab.reports.analysis.journal import RunFolderError, read_run
from tiltlab.reports.analysis.samples import load_samples
from tiltlab.reports.analysis.stats import exponential_smoothing, moving_average
from tiltlab.reports.render.tables import from_means, render_text
from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run

DATA = Path(__file__).parents[1] / "data"


def one(expected=8e-6, **kw) -> SynthMeasurement:
    return SynthMeasurement(expected_g={"x": expected, "y": 0.0, "z": 0.0}, axes=("x",), **kw)


# ------------------------------------------------------------------ σ of a window mean

def test_blocking_matches_s_over_sqrt_n_for_white_noise():
    rng = np.random.default_rng(1)
    ratios, blocks = [], []
    for _ in range(20):
        x = rng.normal(0.0, 1.0, 4001)
        sem, block = blocking_sem(x)
        ratios.append(sem * math.sqrt(x.size))
        blocks.append(block)
    assert np.median(blocks) <= 4  # white noise: little or no blocking (the stopping rule is strict)
    assert abs(np.mean(ratios) - 1.0) < 0.06


def test_blocking_widens_the_error_for_correlated_noise():
    """AR(1) with φ = 0.9: the true σ of the mean is σ/(1-φ)·sqrt((1-φ²))/sqrt(n) ≈ 4.36 σ/sqrt(n);
    the naive s/sqrt(n) would be 4.4× too small."""
    rng = np.random.default_rng(2)
    phi, n = 0.9, 2 ** 14
    ests = []
    for _ in range(12):
        e = rng.normal(size=n)
        y = np.empty(n)
        y[0] = e[0] / math.sqrt(1 - phi * phi)
        for i in range(1, n):
            y[i] = phi * y[i - 1] + e[i]
        ests.append(blocking_sem(y)[0])
    true = 1.0 / (1.0 - phi) / math.sqrt(n)
    assert 0.8 * true < np.mean(ests) < 1.15 * true
    naive = np.std(y) / math.sqrt(n)
    assert np.mean(ests) > 3 * naive


def test_blocking_columns_agrees_with_one_column():
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.normal(size=3001), np.cumsum(rng.normal(size=3001)), np.full(3001, 2.5)])
    sem, blocks = blocking_sem_columns(x)
    for k in range(3):
        s1, b1 = blocking_sem(x[:, k])
        assert sem[k] == pytest.approx(s1, rel=1e-12, abs=0.0)
        assert blocks[k] == b1
    assert sem[2] == 0.0  # a constant (quantised, noise-free) window has no error


def test_exponential_smoothing_is_the_first_order_recursion():
    x = np.random.default_rng(4).normal(size=3000)
    for a in (0.002, 0.1, 0.7):
        s = exponential_smoothing(x, a)
        ref, p = np.empty_like(x), x[0]
        for i, v in enumerate(x):
            p = a * v + (1 - a) * p
            ref[i] = p
        assert np.max(np.abs(s - ref)) < 1e-12
    with pytest.raises(ValueError):
        exponential_smoothing(x, 0.0)


def test_moving_average_of_a_ramp_is_the_ramp_inside():
    x = np.arange(100, dtype=float)
    m = moving_average(x, 5)
    assert np.allclose(m[2:-2], x[2:-2])


# ------------------------------------------------------------------ windows of a run folder

def test_known_increments_are_recovered_within_their_sigma(tmp_path):
    spec = SynthRun([one(e, step=2 + i) for i, e in enumerate([12e-6, 20e-6, -15e-6])],
                    noise_density=0.5e-6, resolution_g=10e-6, seed=5)
    an = A.analyse(make_run(tmp_path / "run", spec))
    assert len(an.measurements) == 3
    for m, e in zip(an.measurements, [12e-6, 20e-6, -15e-6]):
        r = m.results["x"]
        true = math.copysign(abs(e) - 5e-6, e)  # the synthetic dead band
        assert r.expected_g == e
        # σ from blocking ≈ N/sqrt(T) = 0.5 µg/sqrt(Hz)/sqrt(10 s)
        assert r.sigma_g == pytest.approx(0.5e-6 / math.sqrt(10.0), rel=0.25)
        assert abs(r.difference_g - true) < 4 * r.sigma_g
        assert r.ratio == pytest.approx(r.difference_g / e)
        assert r.verdict == "resolved"
        # the other axes are reported, not judged
        assert m.results["y"].verdict == "not-measured" and m.results["y"].resolved is False


def test_the_settling_transient_is_not_in_either_window(tmp_path):
    """synth rings at 20× the step during the settle; a window that included it would be biased by
    far more than σ."""
    spec = SynthRun([one(20e-6)], noise_density=0.05e-6, resolution_g=0.0, seed=6, settle=2.0)
    run = make_run(tmp_path / "run", spec)
    an = A.analyse(run)
    r = an.measurements[0].results["x"]
    assert abs(r.difference_g - 20e-6) < 5 * r.sigma_g
    samples = load_samples(run)
    m = an.measurements[0]
    sl = samples.window(m.before.t1, m.after.t0)
    inside = np.asarray(samples.accel[sl, 0])
    assert inside.max() - inside.min() > 100e-6  # the transient is really there, between the windows


def test_missing_samples_are_counted_and_a_gutted_window_is_not_averaged(tmp_path):
    # before window of measurement 1 is [1, 11] s; lose 2 s of it; measurement 2's before is [24, 34] s: lose 8 s
    spec = SynthRun([one(15e-6, step=2), one(15e-6, step=3)], noise_density=0.2e-6, seed=7,
                    drop=[(3.0, 5.0), (25.0, 33.0)])
    an = A.analyse(make_run(tmp_path / "run", spec))
    m0, m1 = an.measurements
    assert m0.before.missing == pytest.approx(400, abs=2)
    assert m0.results["x"].verdict == "resolved"
    assert "missing" in m0.results["x"].note
    assert m1.before.coverage < 0.5
    assert m1.results["x"].verdict == "no-data" and m1.results["x"].difference_g is None


def test_noise_alone_does_not_resolve_a_step(tmp_path):
    """A sensor that does not move at all (observed 0) under heavy noise: the point ratio sometimes
    exceeds 0.5 by chance, the verdict on the 3σ bound never says resolved."""
    ms = [SynthMeasurement(expected_g={"x": 2e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2 + i,
                           observed_g={"x": 0.0, "y": 0.0, "z": 0.0}) for i in range(40)]
    an = A.analyse(make_run(tmp_path / "run", SynthRun(ms, noise_density=5e-6, dwell=2.0, settle=0.5, gap=0.2, seed=8)))
    ratios = [m.results["x"].ratio for m in an.measurements]
    verdicts = {m.results["x"].verdict for m in an.measurements}
    assert max(ratios) > 0.5  # chance alone crosses the line on the point estimate…
    assert "resolved" not in verdicts  # …but not on the confidence bound
    assert verdicts <= {"below-noise", "inconclusive", "unresolved"}


def test_correlated_noise_widens_sigma_and_keeps_verdicts_honest(tmp_path):
    white = A.analyse(make_run(tmp_path / "w", SynthRun([one(12e-6)], noise_density=0.5e-6, seed=9)))
    red = A.analyse(make_run(tmp_path / "r", SynthRun([one(12e-6)], noise_density=0.5e-6, seed=9, ar1=0.95)))
    sw, sr = white.measurements[0].results["x"].sigma_g, red.measurements[0].results["x"].sigma_g
    # AR(1) with the same marginal σ: var(mean) grows by (1+φ)/(1-φ) = 39 → σ by ~6
    assert 3.5 < sr / sw < 9


# ------------------------------------------------------------------ the verdict rule

@pytest.mark.parametrize("d, e, s, verdict", [
    (6e-6, 10e-6, 0.1e-6, "resolved"),        # 0.6 − 0.03 ≥ 0.5
    (5.2e-6, 10e-6, 0.1e-6, "inconclusive"),  # 0.52 − 0.03 < 0.5 ≤ 0.52 + 0.03
    (4e-6, 10e-6, 0.1e-6, "unresolved"),      # 0.4 + 0.03 < 0.5
    (-6e-6, -10e-6, 0.1e-6, "resolved"),      # signs: the projection on the expected direction
    (6e-6, -10e-6, 0.1e-6, "unresolved"),     # moved the wrong way
    (1e-6, 1e-6, 1e-6, "below-noise"),        # 3σ ≥ |e|/2: cannot decide whatever it observes
    (1e-9, 1e-10, 1e-9, "degenerate"),        # second-order increment
    (None, 1e-5, 1e-7, "no-data"),
])
def test_judge(d, e, s, verdict):
    assert A.judge(d, e, s)[0] == verdict


def test_judge_without_sigma_uses_the_point_estimate_and_says_so():
    v, ratio, lo, hi, note = A.judge(1.1e-5, 9.7e-6, None)
    assert v == "resolved" and lo == hi == ratio and "σ unknown" in note


# ------------------------------------------------------------------ repeats

def test_repeats_are_summarised_per_measure_statement(tmp_path):
    ms = [one(15e-6, step=2, repeat=r, pose_deg={"outer": 0, "middle": 90.0 + r * 1e-4, "inner": 0}) for r in (1, 2, 3)]
    ms += [one(15e-6, step=3, repeat=r) for r in (1, 2)]
    an = A.analyse(make_run(tmp_path / "run", SynthRun(ms, noise_density=0.5e-6, seed=10)))
    assert [len(g.measurement_ids) for g in an.groups] == [3, 2]
    g = an.groups[0].per_axis["x"]
    diffs = [an.measurements[i].results["x"].difference_g for i in range(3)]
    assert g.n == 3
    assert g.mean_difference_g == pytest.approx(np.mean(diffs))
    assert g.spread_g == pytest.approx(np.std(diffs, ddof=1))
    assert g.verdict == "resolved"
    assert an.groups[0].pose_deg["middle"] == pytest.approx(90.0001)  # the group's pose is repeat 1's


# ------------------------------------------------------------------ aborted runs and bad folders

def test_an_aborted_run_keeps_what_was_measured(tmp_path):
    ms = [one(15e-6, step=2 + i) for i in range(3)]
    # each measurement spans 1 + 10 + 2 + 10 = 23 s; cut in the middle of the third
    an_run = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.5e-6, seed=11, cut_after=55.0))
    run = read_run(an_run)
    an = A.analyse(run)
    assert run.status == "faulted"
    assert len(an.measurements) == 2
    assert {w["measurement"] for w in an.incomplete} == {3}  # the third, numbered from 1


def test_a_torn_last_journal_line_is_ignored_with_a_note(tmp_path):
    path = make_run(tmp_path / "run", SynthRun([one()], seed=12))
    with open(path / "journal.jsonl", "a") as f:
        f.write('{"t": 99.0, "event": "lo')
    run = read_run(path)
    assert run.notes and "incomplete" in run.notes[0]
    assert run.status == "completed"


@pytest.mark.parametrize("make, message", [
    (lambda p: p, "no such directory"),
    (lambda p: (p.mkdir(), p)[1], "no journal.jsonl"),
    (lambda p: (p.write_text("x"), p)[1], "not a directory"),
])
def test_not_a_run_folder(tmp_path, make, message):
    with pytest.raises(RunFolderError, match=message):
        read_run(make(tmp_path / "thing"))


def test_a_journal_line_that_is_not_json_in_the_middle_is_an_error_with_its_line(tmp_path):
    path = make_run(tmp_path / "run", SynthRun([one()], seed=13))
    lines = (path / "journal.jsonl").read_text().splitlines()
    lines.insert(2, "garbage")
    (path / "journal.jsonl").write_text("\n".join(lines) + "\n")
    with pytest.raises(RunFolderError, match=r"journal.jsonl:3:"):
        read_run(path)


# ------------------------------------------------------------------ the paper's Tables 3-5

def _paper_rows(table, axes):
    cols = table["columns"]
    out = []
    for row in table["rows"]:
        rec = dict(zip(cols, row))
        pose = (rec.get("alpha_rad"), rec.get("beta_rad")) if "alpha_rad" in rec else None
        out.append({"pose": pose, "repeat": rec["repeat"],
                    **{a: (rec[f"g{a}_before"], rec[f"g{a}_after"]) for a in axes}})
    return out, [[dict(zip(cols, r))[f"g{a}_diff"] for a in axes] for r in table["rows"]]


@pytest.mark.parametrize("name, axes", [("table3_xy_experiment", ("x", "y")), ("table4_z_experiment", ("z",)),
                                        ("table5_triaxial_process_experiment", ("x", "y", "z"))])
def test_paper_tables_reproduce_through_the_same_step(name, axes):
    """Before/after as printed → difference; the printed difference agrees to one unit of its last
    digit (1 µg): both means were rounded to 1e-6 g before printing, the difference apparently not."""
    tables = json.loads((DATA / "paper_tables.json").read_text())
    rows, printed = _paper_rows(tables[name], axes)
    step_g = math.radians(2 / 3600)  # 2 arcsec at full sensitivity, in g: the paper's ~9.7 µg input
    blocks = from_means(rows, axes, expected_g={a: -step_g for a in axes},
                        pose_caption=lambda p: f"α = {p[0]}, β = {p[1]}")
    n_blocks = 3 if name != "table5_triaxial_process_experiment" else 1
    assert len(blocks) == n_blocks and sum(len(b.rows) for b in blocks) == len(rows)
    flat = [r for b in blocks for r in b.rows]
    off = []
    for r, p in zip(flat, printed):
        for a, pd in zip(axes, p):
            d = -r.cells[a].difference_g  # the paper prints before − after
            assert abs(d - pd) <= 1e-6 + 1e-12
            if abs(d - pd) > 1e-12:
                off.append((r.serial, a))
            # 9–12 µg out for a ~9.7 µg input: resolved by the 50 % criterion (σ unknown: point estimate)
            assert r.cells[a].verdict == "resolved"
    text = render_text(blocks, axes, paper_sign=True)
    assert text.splitlines()[0].startswith("Serial\tg_")
    if name == "table3_xy_experiment":
        assert "α = 1.5698, β = 0.0002" in text
        assert off == [(2, "y")]  # 0.003233 − 0.003223 = 10 µg, printed 11 µg
    first = text.splitlines()[2 if n_blocks > 1 else 1].split("\t")
    assert first[1] == f"{rows[0][axes[0]][0]:.6f}"


@pytest.mark.parametrize("verdicts, group", [
    (["resolved", "resolved", "resolved"], "resolved"),
    # the worst repeat decides (IEEE 1293): an inconclusive repeat makes the group inconclusive
    (["resolved", "inconclusive", "inconclusive"], "inconclusive"),
    (["inconclusive", "unresolved", "unresolved"], "unresolved"),
    (["resolved", "unresolved", "unresolved"], "mixed"),  # hysteresis: the first repeat after a slew differs
    (["below-noise", "below-noise"], "below-noise"),
    (["below-noise", "inconclusive"], "inconclusive"),
])
def test_group_verdict(verdicts, group):
    assert A.group_verdict(verdicts) == group


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st

_g = st.floats(min_value=-5e-5, max_value=5e-5, allow_nan=False)
_e = st.floats(min_value=2e-9, max_value=5e-5, allow_nan=False)
_s = st.floats(min_value=0.0, max_value=5e-6, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(d=_g, e=_e, s=_s, neg=st.booleans(), bump=st.floats(min_value=0.0, max_value=2e-5))
def test_verdict_rule_properties(d, e, s, neg, bump):
    e = -e if neg else e
    v, ratio, lo, hi, _ = A.judge(d, e, s)
    if v == "resolved":
        assert lo >= 0.5 and ratio >= 0.5
    if v == "unresolved":
        assert hi < 0.5
    if v in ("resolved", "unresolved", "inconclusive"):
        assert lo <= ratio <= hi
    # more output change along the expected direction never turns a verdict worse
    order = {"unresolved": 0, "inconclusive": 1, "resolved": 2}
    v2 = A.judge(d + (bump if e > 0 else -bump), e, s)[0]
    if v in order and v2 in order:
        assert order[v2] >= order[v]
    # more noise never makes a step resolved that was not
    if v != "resolved":
        assert A.judge(d, e, s * 2 + 1e-9)[0] != "resolved"


def test_few_degrees_of_freedom_widen_the_bound():
    # 0.6 − 3·0.02 = 0.54 ≥ 0.5 passes with a well-known σ; with σ from 7 blocks k ≈ 4.5 and it fails
    assert A.judge(6e-6, 10e-6, 0.2e-6)[0] == "resolved"
    v, _, lo, _, note = A.judge(6e-6, 10e-6, 0.2e-6, dof=7)
    assert v == "resolved" and lo == pytest.approx((6e-6 - A.student_k(3, 7) * 0.2e-6) / 10e-6)
    assert A.judge(5.7e-6, 10e-6, 0.2e-6)[0] == "resolved"
    v, _, _, _, note = A.judge(5.7e-6, 10e-6, 0.2e-6, dof=7)
    assert v == "inconclusive" and "degrees of freedom" in note
    assert A.student_k(3, 7) == pytest.approx(4.53, abs=0.05)  # t(0.99865; 7)
    assert A.student_k(3, None) == 3 and A.student_k(3, 1e4) == pytest.approx(3.0, abs=0.002)


def test_correlated_noise_alone_does_not_resolve_a_step(tmp_path):
    """Strongly correlated noise (AR(1), φ = 0.995 at 200 Hz: a 1-s correlation time) and no response:
    blocking has few blocks, and the t-widened bound still never calls a step resolved."""
    ms = [SynthMeasurement(expected_g={"x": 3e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2 + i,
                           observed_g={"x": 0.0, "y": 0.0, "z": 0.0}) for i in range(30)]
    spec = SynthRun(ms, noise_density=2e-6, dwell=4.0, settle=0.5, gap=0.2, seed=14, ar1=0.995)
    an = A.analyse(make_run(tmp_path / "run", spec))
    verdicts = [m.results["x"].verdict for m in an.measurements]
    assert "resolved" not in verdicts
    assert max(m.results["x"].k_used or 0 for m in an.measurements) > 3.1  # some windows had few blocks


@pytest.mark.parametrize("phi, n, limit", [(0.0, 800, 0.01), (0.9, 800, 0.012), (0.9, 8000, 0.01)])
def test_three_sigma_of_a_noise_only_difference_is_calibrated(phi, n, limit):
    """No step at all, AR(1) noise: how often |after − before| exceeds 3σ of the analysis (nominal
    0.27 %). Blocking alone missed 3.6 % at φ = 0.9 in 800 samples; with the AR(1) floor it stays near
    nominal. 1000 pairs of windows per case, fixed seed."""
    from scipy.signal import lfilter

    from tiltlab.reports.analysis.samples import Samples

    rng = np.random.default_rng(31)
    trials, misses, block = 1000, 0, 50
    for first in range(0, trials, block):  # 50 trials back to back in one series, analysed at once
        ys = []
        for _ in range(block):
            e = rng.normal(size=2 * n + 2000)
            # AR(1) of unit variance, s_i = φ s_{i-1} + sqrt(1 − φ²) e_i from s = 0, its start-up dropped
            ys.append(lfilter([math.sqrt(1 - phi * phi)], [1.0, -phi], e)[2000:] if phi else e[: 2 * n])
        m = np.zeros((2 * n * block, 6))
        m[:, 0] = np.arange(2 * n * block)
        m[:, 1] = np.arange(2 * n * block) / 200.0
        m[:, 2] = np.concatenate(ys)
        s = Samples.from_matrix(m, "test")
        spans = []
        for j in range(block):
            spans += [(2 * n * j / 200.0, (2 * n * j + n - 1) / 200.0), ((2 * n * j + n) / 200.0, (2 * n * j + 2 * n - 1) / 200.0)]
        stats = A.window_stats_many(s, spans, 200.0)
        for wb, wa in zip(stats[0::2], stats[1::2]):
            assert wb.n == wa.n == n and wb.missing == wa.missing == 0
            sigma = math.hypot(wb.sigma_g["x"], wa.sigma_g["x"])
            misses += abs(wa.mean_g["x"] - wb.mean_g["x"]) > 3 * sigma
    assert misses / trials <= limit


@pytest.mark.parametrize("offset", [0.0, 0.3, 0.5, 0.999])
def test_a_window_off_the_sample_grid_has_no_missing_samples(tmp_path, offset):
    """A real-time window opens at a scan, the IMU samples on its own clock: a 10 s window at 200 Hz
    then holds 2000 samples (or 2001 when an end falls on a sample) and none is missing."""
    an = A.analyse(make_run(tmp_path / "run", SynthRun([one(15e-6)], grid_offset=offset, seed=3)))
    for w in (an.measurements[0].before, an.measurements[0].after):
        assert w.n in (2000, 2001)
        assert w.missing == 0 and w.expected_n == w.n
    assert "missing" not in an.measurements[0].results["x"].note


@pytest.mark.parametrize("offset", [0.0, 0.4])
def test_a_sample_lost_at_a_window_edge_is_counted(tmp_path, offset):
    """The first and the last sample of the before-window [1, 11] s lost (seq gaps just outside the
    samples the window still holds), and three in its middle."""
    dt = 1 / 200
    first = 1.0 + offset * dt if offset else 1.0
    last = 11.0 - (1 - offset) * dt if offset else 11.0
    spec = SynthRun([one(15e-6)], grid_offset=offset, seed=3,
                    drop=[(first - 1e-7, first + 1e-7), (last - 1e-7, last + 1e-7), (5.0 + (offset - 0.01) * dt, 5.0 + (offset + 2.01) * dt)])
    an = A.analyse(make_run(tmp_path / "run", spec))
    w = an.measurements[0].before
    assert w.missing == 5 and w.expected_n == w.n + 5
    assert an.measurements[0].after.missing == 0


def test_jittered_sample_times_at_a_window_edge_are_not_a_loss():
    """Hardware: the device's sample times mapped onto the engine's clock jitter by a fraction of a
    period, so a 1 s window at 200 Hz may hold 199 samples without losing one (seq has no gap);
    a lost frame is a seq gap and is counted."""
    from tiltlab.reports.analysis.samples import Samples

    rate, n = 200.0, 1000
    seq = np.arange(n, dtype=float)
    t = seq / rate + 0.0013 + np.random.default_rng(4).uniform(-0.3, 0.3, n) / rate
    t[200] = 1.0 - 0.4 / rate  # the first sample inside [1, 2] jitters late ...
    t[199] = 1.0 - 0.05 / rate  # ... and the one before it lands just outside
    t.sort()
    s = Samples(seq, t, np.zeros((n, 3)), np.zeros(n))
    sl = s.window(1.0, 2.0)
    assert window_missing(s, sl, 1.0, 2.0, rate) == 0
    keep = np.ones(n, bool)
    keep[[300, 301]] = False  # two frames lost inside
    s2 = Samples(seq[keep], t[keep], np.zeros((keep.sum(), 3)), np.zeros(keep.sum()))
    assert window_missing(s2, s2.window(1.0, 2.0), 1.0, 2.0, rate) == 2
