"""Analysis of a run: per measurement and axis the before/after means, their difference, its σ, the
model's expected increment, the ratio and the IEEE 1293 50 % criterion; repeats summarised; per axis a
resolution bracket from a staircase of increments.

The verdict (docs/results.md). IEEE Std 1293 defines resolution as the smallest input increment that
gives an output change of at least 50 % of the change expected from the nominal scale factor. Noise
alone must not make a step "resolved", so the criterion is applied to a one-sided confidence bound:
with d the observed difference projected on the expected direction (d = Δ·sign(e)), e the expected
increment and σ the standard error of the difference,

- resolved      if d − k·σ ≥ f·|e|   (even the pessimistic end of the interval passes),
- unresolved    if d + k·σ <  f·|e|   (even the optimistic end fails),
- inconclusive  otherwise (the measurement cannot tell; more dwell would),

with f = 0.5 and k = 3 by default (widened to the Student-t quantile of the same confidence when σ
rests on few blocks, engine/model/statistics/student.py). `resolved` in result.json is true only for the first. σ is that of
the difference of two window means, σ² = σ_b² + σ_a², each from automated blocking (stats.py), so
correlated noise widens it (floored by an AR(1) fit where blocking has too few correlation times to
work with); the windows are treated as independent of each other (they are separated
by the move and its settling; a drift that is slow against the window is a bias this cannot see — the
report states the before-window drift so a reader can judge).

The resolution bracket of an axis: over the repeat groups (one `measure` statement at one pose and
move, all its repeats) where the axis is measured and the group's verdict is definite, `upper` is the
smallest |expected| that was resolved above every unresolved one and `lower` the largest |expected|
unresolved below `upper`. Then lower < resolution ≤ upper in the criterion's sense. A staircase whose
verdicts are not monotone in the increment is reported as such.
"""

from __future__ import annotations

import functools
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import field, replace
from pathlib import Path

import numpy as np

from tiltlab.engine.base.frozen import record
from tiltlab.engine.lang.signals import AXES, FRAMES
from tiltlab.engine.model.criteria import (
    FRACTION,
    K_SIGMA,
    MIN_COVERAGE,
    decidable,
    window_has_data,
)
from tiltlab.engine.model.noise import Win, back_weights, windows_from_spans
from tiltlab.engine.model.noise import sigma as noise_sigma
from tiltlab.engine.model.statistics.rounding import spread_lsbs
from tiltlab.engine.model.statistics.student import student_k
from tiltlab.engine.model.table_errors.budget import budget as table_budget
from tiltlab.engine.model.window_samples import (
    edge_losses,
    expected_samples,
)
from tiltlab.engine.record.measurement import PlannedMeasurement
from tiltlab.reports.analysis import timeindex, window_blocks
from tiltlab.reports.analysis.adev.gyro_noise import analyse_gyro_noise
from tiltlab.reports.analysis.allan import analyse_windows
from tiltlab.reports.analysis.journal import Run, read_run
from tiltlab.reports.analysis.resident import release_rows
from tiltlab.reports.analysis.samples import Samples, load_samples
from tiltlab.reports.analysis.sigma.quantised import quant_check
from tiltlab.reports.analysis.sigma.ramp import ramp_check
from tiltlab.reports.analysis.sigma.repeats import scatter_check
from tiltlab.reports.analysis.stats import exponential_smoothing, window_sems

# An expected increment below this cannot test any accelerometer (the paper's steps 5 and 7 give its
# measured axes ~1e-10 g); such an axis is reported as degenerate, not judged.
DEGENERATE_G = 1e-9


@record
class Criterion:
    fraction: float = FRACTION
    k_sigma: float = K_SIGMA
    degenerate_g: float = DEGENERATE_G
    min_coverage: float = MIN_COVERAGE


@record
class WindowStats:
    t0: float
    t1: float
    n: int
    expected_n: int | None
    missing: int  # samples absent from the window (time coverage and sequence gaps)
    mean_g: dict[str, float | None]
    sigma_g: dict[str, float | None]  # standard error of the mean (blocking)
    block: dict[str, int]  # samples per independent one: the blocking level's block, or n/n_eff of the AR(1) fit
    drift_g_per_s: dict[str, float | None]  # least-squares slope, for the reader to judge

    @property
    def coverage(self) -> float:
        if not self.expected_n:
            return 1.0 if self.n else 0.0
        return min(1.0, self.n / self.expected_n)


@record
class AxisResult:
    axis: str
    measured: bool
    before_g: float | None
    after_g: float | None
    difference_g: float | None  # after - before
    expected_g: float | None
    ratio: float | None  # difference / expected
    sigma_g: float | None  # standard error of the difference
    ratio_low: float | None  # (d - kσ)/|e| with d projected on sign(e)
    ratio_high: float | None
    verdict: str  # resolved | unresolved | inconclusive | below-noise | quantised | degenerate | no-data | not-measured
    resolved: bool
    note: str = ""
    k_used: float | None = None  # the k of the bounds: k_sigma, widened for σ of few degrees of freedom
    back_g: float | None = None  # the back window's mean (design before-after-back)
    sigma_model_g: float | None = None  # σ of the estimate from the station's noise model (engine/model/noise.py)
    sigma_windows_g: float | None = None  # σ of the estimate from the windows (blocking, AR(1) floor)
    sigma_source: str = "windows"  # what sigma_g is: model | windows | repeats (scaled by the repeats' scatter)
    # u(e): the expected increment's standard uncertainty from the declared table errors (engine/model/
    # budget.py); None when the station declares none
    expected_sigma_g: float | None = None


@record
class MeasurementResult:
    planned: PlannedMeasurement  # the journal's plan of the measurement, as `tiltlab check` predicted it
    before: WindowStats | None
    after: WindowStats | None
    results: dict[str, AxisResult]
    t_start: float | None = None  # before.t0
    t_end: float | None = None  # after.t1 (back.t1 in the before-after-back design)
    back: WindowStats | None = None
    weights: list = field(default_factory=lambda: [-1.0, 1.0])  # of before, after (, back) in the estimate
    # the expected increments' budget (engine/model/table_errors/budget.py): {"terms_g": {kind: {axis: σ}},
    # "second_order_g": {axis}, "combined_g": {axis}, "dominant": {axis: kind}}; None without table.errors
    budget: dict | None = None

    def field(self, name: str, axes=AXES) -> dict:
        return {a: getattr(self.results[a], name) for a in axes if a in self.results}


@record
class GroupAxis:
    axis: str
    n: int
    expected_g: float | None
    mean_difference_g: float | None
    spread_g: float | None  # sample standard deviation over repeats (ddof = 1), None for n < 2
    sigma_mean_g: float | None  # standard error of the mean difference from the windows' σ
    mean_ratio: float | None
    min_ratio: float | None
    max_ratio: float | None
    verdicts: list[str]
    verdict: str  # the common verdict of all repeats, or `mixed`; or the pooled estimate's (below)
    # a quantised output's repeats spread over one LSB (`spread`): the verdict is that of their mean
    # difference, with σ = their scatter / √n and a Student-t k for n − 1 degrees of freedom
    pooled_dof: int | None = None
    pooled_sigma_g: float | None = None
    note: str = ""


@record
class Group:
    key: str
    step: int | None
    line: int | None
    label: str | None
    pose_deg: dict
    move_deg: dict
    axes: list[str]
    measurement_ids: list[int]
    per_axis: dict[str, GroupAxis]


@record
class AxisResolution:
    axis: str
    lower_g: float | None  # largest unresolved increment below `upper`
    upper_g: float | None  # smallest resolved increment above every unresolved one
    resolved_g: list[float]
    unresolved_g: list[float]
    inconclusive_g: list[float]
    monotone: bool
    statement: str
    true_g: float | None = None  # the simulated IMU's configured resolution, when known
    brackets_true: bool | None = None
    untestable_g: list[float] = field(default_factory=list)  # below-noise, degenerate or no-data steps
    degenerate_g: list[float] = field(default_factory=list)  # the second-order ones among them
    mixed_g: list[float] = field(default_factory=list)  # repeats disagreed: counted as failed
    quantised_g: list[float] = field(default_factory=list)  # judged `quantised`: not used
    pooled_g: list[float] = field(default_factory=list)  # judged on the mean over starts spread over one LSB
    lsb_g: float | None = None  # the output step found, when the output is quantised


@record
class Analysis:
    measurements: list[MeasurementResult]
    groups: list[Group]
    resolution: dict[str, AxisResolution]
    criterion: Criterion
    incomplete: list[dict] = field(default_factory=list)  # windows of measurements cut off by the end
    sampled: list[dict] = field(default_factory=list)  # `sample … as NAME` windows: {step, name, stats}
    notes: list[str] = field(default_factory=list)
    sample_rate: float | None = None
    n_samples: int = 0
    samples_source: str = ""
    noise: dict = field(default_factory=dict)  # axis -> allan.AxisNoise of a `sample … as noise` hold
    sigma_checks: dict = field(default_factory=dict)  # axis -> repeat_sigma.ScatterCheck of the run
    ramp_checks: dict = field(default_factory=dict)  # axis -> ramp.RampCheck of the run
    quant_checks: dict = field(default_factory=dict)  # axis -> quantised.QuantCheck of the run
    gyro: dict = field(default_factory=dict)  # axis -> gyro.GyroAxis of the measured rate segments
    gyro_noise: dict = field(default_factory=dict)  # axis -> adev.gyro_noise.GyroNoise of the noise hold


# ------------------------------------------------------------------ windows and verdicts


# Rows of samples per chunk of consecutive windows (in time): found, batched by length, computed, and
# their pages given back (resident.release_rows) before the next; 24 MB of 48-byte sample records.
CHUNK_ROWS = 1 << 19
# Accelerations of one batch of equal-length windows stacked (float64 elements): 4 MiB — few numpy
# calls per window, temporaries small beside the samples (tuned on the 10^7-sample bench).
BATCH_ELEMENTS = 1 << 19
# Threads over the chunks of a long run: the cores this process may use, at most two (the reports'
# machine has two; the analysis is memory-bound beyond that).
THREADS = min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def window_stats_many(samples: Samples, spans, rate: float | None) -> list[WindowStats]:
    """The WindowStats of many windows [(t0, t1), …] at once, in the order given.

    The windows are taken in time order, a chunk of consecutive ones at a time; in a chunk, windows of
    equal length are stacked into one (windows × 3, n) array and reduced along its rows
    (stats.window_sems: blocking and AR(1) from one pass of sums per level), so thousands of windows
    cost a few numpy calls per chunk instead of a dozen per window. The numbers are those of the
    reference, one window at a time (tests/stats_reference.py `window_stats_reference`), up to float64
    rounding (tests/reports/test_window_batch.py). Each chunk's pages of a memory-mapped samples.bin
    are given back when it is done (reports/analysis/resident.py), so the peak memory is that of a
    chunk, not of the file. A window longer than window_blocks.LONG_ROWS is not stacked: it is read in
    blocks of its rows (reports/analysis/window_blocks.py), so no window's length sets the peak either.
    """
    spans = [(float(a), float(b)) for a, b in spans]
    k = len(spans)
    out: list[WindowStats | None] = [None] * k
    if not k:
        return []
    t, seq, accel = (np.asarray(a) for a in (samples.t, samples.seq, samples.accel))  # plain views
    total = len(samples)
    lo = np.array([a for a, _ in spans], dtype=np.float64)
    hi = np.array([b for _, b in spans], dtype=np.float64)
    order = np.argsort(lo, kind="stable")
    starts = lo[order]
    chunk_s = CHUNK_ROWS / (rate or samples.rate() or 200.0)
    empty = {axis: None for axis in AXES}
    chunks = []
    pos = 0
    while pos < k:
        # the next chunk: consecutive windows (by start) starting within about CHUNK_ROWS samples
        end = max(pos + 1, int(np.searchsorted(starts, starts[pos] + chunk_s, side="right")))
        chunks.append(order[pos:end])
        pos = end

    def chunk(sel: np.ndarray) -> None:
        i0 = timeindex.search(t, lo[sel], "left")
        i1 = np.maximum(i0, timeindex.search(t, hi[sel], "right"))
        lengths = i1 - i0
        for n in sorted(set(lengths.tolist())):  # not np.unique: it imports numpy.ma, for every report
            these = np.flatnonzero(lengths == n)
            if n == 0:
                for j in sel[these].tolist():
                    t0, t1 = spans[j]
                    t0_us, t1_us = int(round(t0 * 1e6)), int(round(t1 * 1e6))
                    missing = expected_samples((t1_us - t0_us) / 1e6, rate) if rate else 0
                    out[j] = WindowStats(t0, t1, 0, missing if (rate or missing) else None, missing, dict(empty),
                                         dict(empty), {a: 0 for a in AXES}, dict(empty))
                continue
            if n > window_blocks.LONG_ROWS:  # read in blocks, not stacked whole: flat memory for any length
                for j, i in zip(sel[these].tolist(), i0[these].tolist()):
                    _long(samples, spans, j, i, n, rate, total, out)
                continue
            per = max(1, BATCH_ELEMENTS // (3 * n))
            for b0 in range(0, these.size, per):
                part = these[b0 : b0 + per]
                _batch(samples, spans, sel[part], i0[part], n, rate, total, out)
        release_rows((t, seq, accel), int(i0.min()) - 2 * timeindex.HALF, int(i1.max()) + 2 * timeindex.HALF)

    workers = min(THREADS, len(chunks))
    if workers > 1:
        # numpy releases the GIL in its loops over a batch; each chunk writes its own entries of `out`,
        # and a window's numbers do not depend on the batch it is in (tests/test_stats.py)
        with ThreadPoolExecutor(workers) as pool:
            for _ in pool.map(chunk, chunks):
                pass
    else:
        for sel in chunks:
            chunk(sel)
    return out  # type: ignore[return-value]


def _batch(samples: Samples, spans, idx, starts, n: int, rate, total: int, out: list) -> None:
    """The windows `idx` (all of n samples, starting at `starts`) into out[idx]."""
    w = len(idx)
    A = np.empty((w, 3, n))
    T = np.empty((w, n))
    Q = np.empty((w, n))
    t, seq, accel = (np.asarray(a) for a in (samples.t, samples.seq, samples.accel))  # plain views
    for j, i in enumerate(starts.tolist()):
        A[j] = accel[i : i + n].T
        T[j] = t[i : i + n]
        Q[j] = seq[i : i + n]
    # lost frames inside: seq gaps beyond 1. Where seq only increases (every run the runtime
    # writes), they sum to last − first − (n − 1); the gaps are added up only where it does not.
    rising = (Q[:, 1:] > Q[:, :-1]).all(axis=1)
    inner = Q[:, -1] - Q[:, 0] - (n - 1)
    if not rising.all():
        bad = np.flatnonzero(~rising)
        gaps = np.diff(Q[bad], axis=1)
        inner[bad] = np.maximum(gaps - 1.0, 0.0).sum(axis=1)  # seq holds integers, exact in float64
    means = A.mean(axis=2)  # (w, 3)
    A -= means[:, :, None]
    T -= T.mean(axis=1, keepdims=True)
    denom = np.einsum("wn,wn->w", T, T)
    # einsum, not matmul: BLAS would start its threads for these small products, which on a loaded
    # machine spin against the other processes (`rows @ tc` per window took seconds that way)
    with np.errstate(divide="ignore", invalid="ignore"):
        slopes = np.einsum("wan,wn->wa", A, T) / denom[:, None]
    sems, blocks, ar_sems, n_eff = window_sems(A.reshape(3 * w, n), centred=True)
    # The larger of blocking and an AR(1) fit (stats.py: blocking is optimistic in windows of few
    # correlation times); `block` then records the AR(1)'s samples per independent one.
    use_ar = np.nan_to_num(ar_sems, nan=0.0) > np.nan_to_num(sems, nan=0.0)
    sems = np.where(use_ar, ar_sems, sems).reshape(w, 3)
    blocks = np.where(use_ar, np.maximum(1, np.round(n / np.maximum(n_eff, 1.0))).astype(int), blocks).reshape(w, 3)
    _store(samples, spans, idx, starts, n, rate, total, out, means, sems, blocks, slopes, denom, inner,
           Q[:, 0], Q[:, -1])


def _long(samples: Samples, spans, wi: int, i: int, n: int, rate, total: int, out: list) -> None:
    """Window `wi` of n samples starting at row i, longer than window_blocks.LONG_ROWS: read in blocks
    (reports/analysis/window_blocks.py) instead of stacked whole, into out[wi] as `_batch` would."""
    t, seq, accel = (np.asarray(a) for a in (samples.t, samples.seq, samples.accel))  # plain views
    r = window_blocks.long_window(t, seq, accel, i, n)
    sems, blocks = r["sems"], r["blocks"]
    use_ar = np.nan_to_num(r["ar_sems"], nan=0.0) > np.nan_to_num(sems, nan=0.0)
    sems = np.where(use_ar, r["ar_sems"], sems)
    blocks = np.where(use_ar, np.maximum(1, np.round(n / np.maximum(r["n_eff"], 1.0))).astype(int), blocks)
    _store(samples, spans, np.array([wi]), np.array([i]), n, rate, total, out, r["means"][None], sems[None],
           blocks[None], r["slopes"][None], np.array([r["denom"]]), np.array([r["inner"]]),
           np.array([r["q_first"]]), np.array([r["q_last"]]))


def _store(samples: Samples, spans, idx, starts, n: int, rate, total: int, out: list, means, sems, blocks, slopes,
           denom, inner, q_first, q_last) -> None:
    """The WindowStats of windows `idx` (n samples each, from rows `starts`) from their reductions
    (w, 3) and (w,), into out[idx]."""
    t, seq = np.asarray(samples.t), np.asarray(samples.seq)
    sems_l, blocks_l, means_l, slopes_l = sems.tolist(), blocks.tolist(), means.tolist(), slopes.tolist()
    for j, (wi, i) in enumerate(zip(idx.tolist(), starts.tolist())):
        t0, t1 = spans[wi]
        t0_us, t1_us = int(round(t0 * 1e6)), int(round(t1 * 1e6))
        missing = int(inner[j]) + edge_losses(
            int(q_first[j]), int(q_last[j]), int(round(float(t[i]) * 1e6)), int(round(float(t[i + n - 1]) * 1e6)),
            int(seq[i - 1]) if i > 0 else None, int(seq[i + n]) if i + n < total else None, t0_us, t1_us, rate)
        expected_n = n + missing if (rate or missing) else None
        good = denom[j] > 0
        mean = dict(zip(AXES, means_l[j]))
        sigma = {a: None if math.isnan(v) else v for a, v in zip(AXES, sems_l[j])}
        block = dict(zip(AXES, blocks_l[j]))
        drift = dict(zip(AXES, slopes_l[j])) if good else dict.fromkeys(AXES)
        out[wi] = WindowStats(t0, t1, n, expected_n, missing, mean, sigma, block, drift)


def judge(difference: float | None, expected: float | None, sigma: float | None,
          criterion: Criterion = Criterion(), dof: float | None = None,
          expected_sigma: float | None = None, dominant: str | None = None
          ) -> tuple[str, float | None, float | None, float | None, str]:
    """(verdict, ratio, ratio_low, ratio_high, note) of one axis of one measurement; `dof` is the
    degrees of freedom of σ (None: known well enough, k is used as it is). `expected_sigma`: u(e),
    the expected increment's uncertainty from the table's declared errors, `dominant` its largest
    term: the bounds then use the combined uncertainty of the ratio, u(r)·|e| = √(σ² + (r·u(e))²)
    (GUM), and an undecided step whose u(e) outweighs σ says so, naming the term."""
    if expected is None:
        return "no-data", None, None, None, "the journal gives no expected increment for this axis"
    if difference is None:
        return "no-data", None, None, None, "no samples in a window"
    if abs(expected) < criterion.degenerate_g:
        return ("degenerate", None, None, None,
                f"the expected increment ({expected:.2g} g) is too small to test a resolution")
    ratio = difference / expected
    d = difference * math.copysign(1.0, expected)
    note = ""
    if sigma is None:
        sigma = 0.0
        note = "σ unknown (the verdict uses the point estimate)"
    k = student_k(criterion.k_sigma, dof)
    if k > 1.05 * criterion.k_sigma:
        note = (note + "; " if note else "") + (
            f"σ rests on {dof:.0f} degrees of freedom (correlated noise, few blocks): k widened to {k:.2f}")
    ks = k * sigma
    table_part = abs(d) * expected_sigma / abs(expected) if expected_sigma else 0.0
    if table_part:
        kc = k * math.sqrt(sigma * sigma + table_part * table_part)
        lo = (d - kc) / abs(expected)
        hi = (d + kc) / abs(expected)
    else:
        lo = (d - ks) / abs(expected)
        hi = (d + ks) / abs(expected)
    f = criterion.fraction
    # engine/model/criteria.py's rule, the one `tiltlab check` applies before the run (W452)
    if ks > 0 and not decidable(expected, sigma, k, f):
        # Neither a perfect sensor (d = |e|) nor a dead one (d = 0) could leave the kσ interval on one
        # side of f·|e|: this measurement cannot test the criterion at all, whatever it observed.
        return ("below-noise", ratio, lo, hi,
                f"the expected increment ({expected:.3g} g) is below what this dwell can resolve "
                f"({k:.3g}σ = {ks:.2g} g); a longer dwell or a larger step is needed")
    if lo >= criterion.fraction:
        verdict = "resolved"
    elif hi < criterion.fraction:
        verdict = "unresolved"
    elif table_part > sigma:
        verdict = "inconclusive"
        note = (note + "; " if note else "") + (
            f"the expected increment is too uncertain to decide: u(e) = {expected_sigma:.2g} g "
            f"({100 * expected_sigma / abs(expected):.2g} % of it) outweighs the noise σ = {sigma:.2g} g, and the "
            f"{k:.3g}u interval of the ratio [{lo:.3f}, {hi:.3f}] straddles {criterion.fraction:g}; dominant term: "
            f"{dominant or 'the table'} (table.errors); a larger step or a better-known table would decide it")
    else:
        verdict = "inconclusive"
        need = k * sigma / abs(d - criterion.fraction * abs(expected)) if d != criterion.fraction * abs(expected) else math.inf
        note = (note + "; " if note else "") + (
            f"the {k:.3g}σ interval of the ratio [{lo:.3f}, {hi:.3f}] straddles {criterion.fraction:g}"
            + (f"; about {need ** 2:.1f}× the dwell would decide it" if math.isfinite(need) else ""))
    return verdict, ratio, lo, hi, note


def axis_from_means(axis: str, measured: bool, before: float | None, after: float | None,
                    expected: float | None, sigma: float | None, criterion: Criterion = Criterion(),
                    note: str = "", dof: float | None = None, expected_sigma: float | None = None,
                    dominant: str | None = None) -> AxisResult:
    """One axis of one measurement from its two means — the step shared by run folders and by the
    paper's tables (which give only the means)."""
    diff = after - before if before is not None and after is not None else None
    if not measured:
        ratio = diff / expected if diff is not None and expected and abs(expected) >= criterion.degenerate_g else None
        return AxisResult(axis, False, before, after, diff, expected, ratio, sigma, None, None,
                          "not-measured", False, note)
    verdict, ratio, lo, hi, why = judge(diff, expected, sigma, criterion, dof, expected_sigma, dominant)
    return AxisResult(axis, True, before, after, diff, expected, ratio, sigma, lo, hi, verdict,
                      verdict == "resolved", "; ".join(x for x in (note, why) if x),
                      student_k(criterion.k_sigma, dof) if sigma else None, expected_sigma_g=expected_sigma)


# The verdicts an undithered quantised output can make false (reports/analysis/sigma/quantised.py).
JUDGED = ("resolved", "unresolved", "inconclusive", "below-noise")

# The cross-check of the model by the windows: a window σ (blocking) this much above the model's σ of
# the same estimate says the run was noisier than the station's noise model, and σ is taken from the
# windows instead (with a note). Blocking scatters by ~10 % on windows of a minute, hence the margin.
MODEL_EXCESS = 1.5

# The dead band's history of a step (engine/model/deadband.py, the journal's `history`), when it is not a
# first step: the verdict then does not test the resolution it names, and the note says why.
HISTORY_NOTES = {
    "continuation": ("dead band: a continuation of the last step in the same direction (the play was already "
                     "taken up), so the output follows the step in full and a step below the resolution can "
                     "pass; `approach: true` makes every repeat a first step"),
    "reversal": ("dead band: a reversal of the last motion (the play was taken up against the step), so the "
                 "output moves only after the whole dead band and a step up to twice the resolution can fail; "
                 "`approach: true` makes every repeat a first step"),
}


@functools.lru_cache(maxsize=4096)
def _model_sigma_at(model, wins) -> float:
    return noise_sigma(model, wins)


def _model_sigma(model, wins) -> float:
    """The noise model's σ of a measurement's estimate. It depends on the windows' lengths, spacing and
    weights only (engine/model/noise.py: any origin), so the windows are put on the first one's start and the
    value is shared by every repeat of the same design instead of computed per measurement."""
    s0 = wins[0].start
    return _model_sigma_at(model, tuple(Win(w.start - s0, w.length, w.weight) for w in wins))


def design_weights(ev: dict) -> tuple[list[tuple[float, float]], list[float], str]:
    """The windows of a measurement event and the weights of their means in its estimate:
    before/after (−1, +1), or before/after/back (−w₁, +1, −w₂), the weights that interpolate the
    reference linearly to the after window's centre (engine/noise.back_weights)."""
    b0, b1 = (float(v) for v in ev["before"])
    a0, a1 = (float(v) for v in ev["after"])
    if ev.get("back"):
        c0, c1 = (float(v) for v in ev["back"])
        w1, w2 = back_weights(0.5 * (b0 + b1), 0.5 * (a0 + a1), 0.5 * (c0 + c1))
        return [(b0, b1), (a0, a1), (c0, c1)], [-w1, 1.0, -w2], "before-after-back"
    return [(b0, b1), (a0, a1)], [-1.0, 1.0], "before-after"


def analyse_measurement(ev: dict, samples: Samples, rate: float | None,
                        criterion: Criterion = Criterion(), noise_models: dict | None = None,
                        stats: list[WindowStats] | None = None, data_sigma: dict | None = None,
                        ramps: dict | None = None, quantised: dict | None = None,
                        budget: dict | None = None) -> MeasurementResult:
    """One measurement event; `stats`: its windows' WindowStats when already computed (`analyse`
    computes those of all measurements in one `window_stats_many`); `data_sigma`: axis -> the
    repeat_sigma.ScatterCheck that rejected the σ of that axis (σ then scaled by its ratio, k by its
    degrees of freedom); `ramps`: axis -> the ramp.RampCheck that found a linear drift of the run (the
    estimate corrected for it, its uncertainty added to σ); `quantised`: axis -> the
    quantised.QuantCheck of an output found quantised (a verdict it can move becomes `quantised`);
    `budget`: its expected increments' budget (`budgets`), None without declared table errors."""
    spans, weights, design = design_weights(ev)
    planned = PlannedMeasurement.from_journal(ev)
    if planned.design != design:
        raise ValueError(f"design {planned.design} with the windows of {design}")
    if stats is None:
        stats = window_stats_many(samples, spans, rate)
    wb, wa = stats[0], stats[1]
    wc = stats[2] if len(stats) > 2 else None
    names = ["before", "after", "back"]
    axes = planned.axes
    expected = planned.expected_g
    wins = windows_from_spans(spans, weights)
    seq = ev.get("sequential")
    if seq:  # the sequential test's verdict: its z at the window's actual length (engine/model/statistics/sequential.py)
        criterion = replace(criterion, k_sigma=float(seq["z"]))
    results = {}
    for axis in AXES:
        measured = axis in axes
        short = [(names[i], w) for i, w in enumerate(stats) if not window_has_data(w.n, w.missing, criterion.min_coverage)]
        if short:
            what = ", ".join(f"{name} window has {w.n} of {w.expected_n or '?'} samples" for name, w in short)
            results[axis] = AxisResult(axis, measured, wb.mean_g[axis], wa.mean_g[axis], None,
                                       _f(expected.get(axis)), None, None, None, None,
                                       "no-data" if measured else "not-measured", False, what)
            continue
        sig = [w.sigma_g[axis] for w in stats]
        s_win = (math.sqrt(sum((c * s) ** 2 for c, s in zip(weights, sig))) if all(s is not None for s in sig) else None)
        dof = None
        if s_win:
            # blocks at the chosen level, less one, per window; combined by Welch–Satterthwaite
            parts = [(abs(c) * s, max(w.n // max(w.block[axis], 1) - 1, 1)) for c, s, w in zip(weights, sig, stats)]
            num = sum(p * p for p, _ in parts) ** 2
            den = sum(p ** 4 / n for p, n in parts)
            dof = num / den if num and den else None
        model = (noise_models or {}).get(axis)
        s_model = _model_sigma(model, wins) if model is not None and not model.empty else None
        note = ""
        if stats[0].missing + stats[1].missing + (wc.missing if wc else 0):
            note = f"{sum(w.missing for w in stats)} samples missing from the windows"
        sigma, source = s_win, "windows"
        if s_model:
            if s_win is not None and s_win > MODEL_EXCESS * s_model:
                note = (note + "; " if note else "") + (
                    f"the windows' σ ({s_win:.2g} g) exceeds the station's noise model ({s_model:.2g} g, "
                    f"{model.describe()}) by {s_win / s_model:.2g}×: noise or drift beyond the model; σ is the windows'")
            else:
                sigma, source, dof = s_model, "model", None
        ramp = (ramps or {}).get(axis)
        gain = ramp.gain_s(spans, weights) if ramp is not None and measured else 0.0
        if gain and sigma:
            sigma = math.sqrt(sigma ** 2 + (gain * ramp.se_g_per_s) ** 2)
            note = (note + "; " if note else "") + ramp.sentence()
        check = (data_sigma or {}).get(axis)
        if check is not None and measured and sigma:
            sigma, source, dof = sigma * check.ratio, "repeats", check.dof
            note = (note + "; " if note else "") + check.sentence()
        means = [w.mean_g[axis] for w in stats]
        before = means[0]
        if wc is not None and None not in means:
            # the reference the after window is compared with: before and back interpolated
            before = -(weights[0] * means[0] + weights[2] * means[2])
        if gain and before is not None:
            before = before + ramp.slope_g_per_s * gain  # after − before is then corrected by −ŝ·G
        if seq and measured:
            note = (note + "; " if note else "") + sequential_note(seq, spans[1])
        kind = planned.history.get(axis)
        if measured and kind in HISTORY_NOTES:
            note = (note + "; " if note else "") + HISTORY_NOTES[kind]
        u_e = budget["combined_g"][axis] if budget else None
        r = axis_from_means(axis, measured, before, means[1], _f(expected.get(axis)), sigma, criterion, note, dof,
                            u_e, budget["dominant"][axis] if budget else None)
        r.expected_sigma_g = u_e
        qc = (quantised or {}).get(axis)
        if qc is not None and measured and r.verdict in JUDGED:
            bound = qc.bias_g * sum(abs(c) for c in weights)  # each window's mean off by up to β
            if bound > (sigma or 0.0):
                r.verdict, r.resolved = "quantised", False
                r.note = "; ".join(x for x in (r.note, qc.sentence(bound)) if x)
        r.before_g = means[0]
        r.back_g = means[2] if wc is not None else None
        r.sigma_model_g, r.sigma_windows_g, r.sigma_source = s_model, s_win, source
        results[axis] = r
    return MeasurementResult(planned=planned, before=wb, after=wa, results=results, t_start=spans[0][0],
                             t_end=spans[-1][1], back=wc, weights=weights, budget=budget)


def sequential_note(seq: dict, after_span) -> str:
    """The verdict note of a window with `stop_when_decided` (docs/results.md)."""
    length = float(after_span[1]) - float(after_span[0])
    return (f"sequential: the after window ended at look {seq['look']} of {seq['looks']} ({length:.4g} s of "
            f"{float(seq['dwell_s']):.4g} s), judged at z = {float(seq['z']):.3g}; each wrong verdict has a "
            f"probability of at most {float(seq['error_rate']):.3g} (confidence {float(seq['confidence']):g}, "
            "its error shared equally by the looks)")


def _f(v) -> float | None:
    return None if v is None else float(v)


# ------------------------------------------------------------------ repeats and staircase

def _key(m: MeasurementResult) -> str:
    def r(d):
        return ",".join(f"{k}={float(v):.9f}" for k, v in sorted(d.items()))
    p = m.planned
    return f"{p.step}|{p.line}|{p.label}|{r(p.move_deg)}|{','.join(p.axes)}"


def _mean(xs: list[float]) -> float:
    """np.mean of a short list, bit for bit: below 8 numbers numpy adds them in order, as sum() does,
    without the cost of making an array (thousands of groups × axes × fields)."""
    return sum(xs) / len(xs) if len(xs) < 8 else float(np.mean(xs))


def _std1(xs: list[float]) -> float:
    """np.std(xs, ddof=1), bit for bit in the same way."""
    n = len(xs)
    if n >= 8:
        return float(np.std(xs, ddof=1))
    m = sum(xs) / n
    return math.sqrt(sum((v - m) * (v - m) for v in xs) / (n - 1))


def spread_pooled(members: list[MeasurementResult], axis: str, lsb_g: float,
                  criterion: Criterion) -> tuple[str, float | None, int, str] | None:
    """(verdict, σ, ν, note) of a repeat group of a quantised axis judged on its mean difference, where
    its repeats are first steps whose starting points a `spread` put evenly over one LSB (docs/results.md,
    "A quantised output"); None where it is not such a group (then its repeats' verdicts stand).

    The output's mean error is a periodic function of where the input sits on the LSB grid; over n
    starting points evenly spread over one period its mean vanishes (up to the n-th harmonic, which the
    noise damps by exp(−2π²n²σ_n²/q²)), so the mean difference is the true output change; its σ is the
    scatter of the differences over √n (the rounding's pose dependence and the noise, both), judged with
    the Student-t quantile for n − 1 degrees of freedom, floored by the noise's σ of a mean."""
    n = len(members)
    ps = [m.planned for m in members]
    rs = [m.results.get(axis) for m in members]
    if n < 2 or any(p.spread_deg is None or axis not in p.axes for p in ps) or any(
            r is None or r.difference_g is None or r.expected_g is None for r in rs):
        return None
    if any(p.history.get(axis) not in (None, "first-step") for p in ps):
        return None
    move = max(abs(v) for v in ps[0].move_deg.values())
    e = _mean([r.expected_g for r in rs])
    m = spread_lsbs(ps[0].spread_deg, move, e, lsb_g, n)  # the spread in LSBs of the output
    if m is None:
        return None
    d = [r.difference_g for r in rs]
    # the noise's own σ (the model's, else the windows'), not σ as a scatter check scaled it: that
    # scatter is this very pose dependence, which the mean over the spread cancels
    sig = [r.sigma_model_g or r.sigma_windows_g for r in rs]
    floor = math.sqrt(sum(x * x for x in sig)) / n if all(sig) else 0.0
    sigma = max(_std1(d) / math.sqrt(n), floor)
    verdict, ratio, lo, hi, why = judge(_mean(d), e, sigma, criterion, n - 1)
    note = (f"judged on the mean of {n} first steps whose starts spread over {m} LSB ({fmt_g(lsb_g)}): "
            f"ratio {ratio:.3f} in [{lo:.3f}, {hi:.3f}], σ {fmt_g(sigma)} from their scatter "
            f"(Student-t, {n - 1} degrees of freedom)" if ratio is not None and lo is not None else why)
    return verdict, sigma, n - 1, note


def group_repeats(measurements: list[MeasurementResult], quantised: dict | None = None,
                  criterion: Criterion = Criterion()) -> list[Group]:
    """The repeats of one `measure` (repeat 1, 2, … in a row, same step, line and move) form a group;
    its pose is that of repeat 1 (a measure without `return` steps on from where the last one ended).
    `quantised`: axis -> the QuantCheck of an output found quantised, whose `spread` groups are judged
    on their pooled mean (`spread_pooled`)."""
    groups: dict[str, Group] = {}
    members: dict[str, list[MeasurementResult]] = {}
    current = None
    for m in measurements:
        k, p = _key(m), m.planned
        if current is None or p.repeat <= 1 or not current.startswith(k + "#"):
            current = f"{k}#{len(groups)}"
            groups[current] = Group(current, p.step, p.line, p.label, p.pose_deg, p.move_deg, list(p.axes), [], {})
            members[current] = []
        groups[current].measurement_ids.append(p.id)
        members[current].append(m)
    for k, g in groups.items():
        for axis in AXES:
            rs = [m.results[axis] for m in members[k]]
            diffs = [r.difference_g for r in rs if r.difference_g is not None]
            ratios = [r.ratio for r in rs if r.ratio is not None]
            sig = [r.sigma_g for r in rs if r.sigma_g is not None]
            exp = [r.expected_g for r in rs if r.expected_g is not None]
            verdicts = [r.verdict for r in rs]
            g.per_axis[axis] = GroupAxis(
                axis=axis, n=len(rs),
                expected_g=_mean(exp) if exp else None,
                mean_difference_g=_mean(diffs) if diffs else None,
                spread_g=_std1(diffs) if len(diffs) >= 2 else None,
                sigma_mean_g=float(math.sqrt(sum(s * s for s in sig)) / len(sig)) if sig and len(sig) == len(diffs) else None,
                mean_ratio=_mean(ratios) if ratios else None,
                min_ratio=float(min(ratios)) if ratios else None,
                max_ratio=float(max(ratios)) if ratios else None,
                verdicts=verdicts,
                verdict=group_verdict(verdicts),
            )
            qc = (quantised or {}).get(axis)
            pooled = spread_pooled(members[k], axis, qc.lsb_g, criterion) if qc is not None else None
            if pooled is not None:
                ga = g.per_axis[axis]
                ga.verdict, ga.pooled_sigma_g, ga.pooled_dof, ga.note = pooled
    return list(groups.values())


def group_verdict(verdicts: list[str]) -> str:
    """The verdict of a repeat group: the worst repeat decides (IEEE 1293's minimum input change that
    gives at least 50 % must give it every time).

    - `resolved` only when every repeat is resolved;
    - `unresolved` when every repeat that decided was unresolved (inconclusive ones do not save it);
    - `mixed` when resolved and unresolved repeats conflict (counted as not resolved in the bracket,
      and said so in the statement: the dead band's history often is why, docs/results.md);
    - `quantised` when a repeat is (an undithered output: one pose cannot decide);
    - `inconclusive` when a repeat is inconclusive (or untestable) and none failed;
    - otherwise the common untestable verdict (below-noise, degenerate, no-data)."""
    vs = set(verdicts)
    if not vs:
        return "no-data"
    if "quantised" in vs:  # the repeats at one pose share the rounding's error: none of them decides
        return "quantised"
    if "unresolved" in vs:
        return "mixed" if "resolved" in vs else "unresolved"
    if vs == {"resolved"}:
        return "resolved"
    if len(vs) == 1:
        return vs.pop()
    return "inconclusive"


def resolution_bracket(groups: list[Group], axis: str, true_g: float | None = None,
                       lsb_g: float | None = None) -> AxisResolution:
    """The IEEE 1293 resolution of an axis: the largest, over the input range, of the minimum input
    change that gives at least 50 % of the expected output change. A failed step (unresolved, or mixed:
    the worst repeat decides) anywhere in the range puts the resolution above it; so the bracket is
    `lower` = the largest failed step, `upper` = the smallest resolved step above it."""
    res, unres, mixed, inc, untestable, degenerate, quant, pooled = [], [], [], [], [], [], [], []
    for g in groups:
        if axis not in g.axes:
            continue
        ga = g.per_axis[axis]
        if ga.expected_g is None:
            continue
        e = abs(ga.expected_g)
        if ga.pooled_dof is not None:
            pooled.append(e)
        if ga.verdict == "resolved":
            res.append(e)
        elif ga.verdict == "unresolved":
            unres.append(e)
        elif ga.verdict == "mixed":
            mixed.append(e)
        elif ga.verdict == "inconclusive":
            inc.append(e)
        elif ga.verdict == "quantised":
            quant.append(e)
        elif ga.verdict in ("below-noise", "degenerate", "no-data"):
            untestable.append(e)
            if ga.verdict == "degenerate":
                degenerate.append(e)
    res, unres, mixed, inc = sorted(res), sorted(unres), sorted(mixed), sorted(inc)
    failed = sorted(unres + mixed)
    top_fail = max(failed) if failed else None
    above = [e for e in res if top_fail is None or e > top_fail]
    upper = min(above) if above else None
    lower = top_fail
    monotone = not (res and failed and min(res) < max(failed))
    out = AxisResolution(axis, lower, upper, res, unres, inc, monotone, "", untestable_g=sorted(untestable),
                         degenerate_g=sorted(degenerate), mixed_g=mixed, quantised_g=sorted(quant), lsb_g=lsb_g,
                         pooled_g=sorted(pooled))
    if true_g is not None and true_g > 0:
        out.true_g = true_g
        if upper is not None and lower is not None:
            out.brackets_true = lower < true_g <= upper
    out.statement = statement(out)
    return out


def fmt_g(v: float | None) -> str:
    """A value in g as a reader wants it: µg below 1 mg, mg below 1 g."""
    if v is None:
        return "—"
    a = abs(v)
    if a == 0:
        return "0 µg"
    if a < 1e-8:
        return f"{v * 1e9:.4g} ng"
    if a < 1e-3:
        return f"{v * 1e6:.4g} µg"
    if a < 1.0:
        return f"{v * 1e3:.5g} mg"
    return f"{v:.7g} g"


# A step of exactly the resolution changes the output by exactly half the expected change (IEEE 1293's
# definition, and the simulator's dead band after a slew): the criterion's borderline, which a confidence
# bound cannot pass, so the configured value lands on the bracket's open lower end.
BORDERLINE = ("a step of exactly the resolution gives exactly half the expected change, the criterion's "
              "borderline, which the confidence bound counts as not resolved; the result agrees with it.")


def _steps(n: int) -> str:
    return "1 step" if n == 1 else f"{n} steps"


def _list(values: list[float]) -> str:
    """1 µg, 2 µg and 5 µg — the steps named in a sentence, smallest first, each once."""
    vs = [fmt_g(v) for v in sorted(set(values))]
    return vs[0] if len(vs) == 1 else ", ".join(vs[:-1]) + " and " + vs[-1]


def statement(r: AxisResolution) -> str:
    """The resolution sentence of one axis. Every number in it comes from the lists of `r` (the same
    lists result.json gives as resolution.<axis>), so the sentence cannot say more than the tables."""
    ax = f"{r.axis} axis"
    failed = sorted(r.unresolved_g + r.mixed_g)
    tested = sorted(r.resolved_g + failed + r.inconclusive_g + r.untestable_g + r.quantised_g)
    if not tested:
        return f"The {ax} was not measured."
    parts = []
    if r.upper_g is not None:
        passed_from = [e for e in r.resolved_g if e >= r.upper_g]
        smaller = [e for e in tested if e < r.upper_g]
        passed = (f"every repeat of the {_steps(len(passed_from))} of {_list(passed_from)} produced at least half "
                  f"the expected output change" if len(passed_from) > 1 else
                  f"every repeat of the step of {fmt_g(r.upper_g)} produced at least half the expected output change")
        if r.lower_g is not None:
            parts.append(f"The {ax} resolution lies between {fmt_g(r.lower_g)} and {fmt_g(r.upper_g)}: {passed}, "
                         f"and the step of {fmt_g(r.lower_g)} did not"
                         + (" in every repeat." if r.lower_g in r.mixed_g else "."))
        else:
            parts.append(f"The {ax} resolution is {fmt_g(r.upper_g)} or better: {passed}.")
            if smaller:
                parts.append(f"Smaller steps were tested ({_list(smaller)}) but gave no definite failure, so no "
                             "lower limit can be given.")
            else:
                parts.append("No smaller step was tested, so no lower limit can be given.")
    elif r.lower_g is not None:
        parts.append(f"The {ax} resolution is coarser than {fmt_g(r.lower_g)}: no step up to {fmt_g(r.lower_g)} "
                     "produced half the expected output change in every repeat"
                     + (f", and no larger step was resolved ({_list([e for e in tested if e > r.lower_g])} "
                        "tested)." if any(e > r.lower_g for e in tested) else ", and no larger step was tested."))
    elif len(r.untestable_g) == len(tested):
        parts.append(f"No resolution can be given for the {ax}: "
                     + ("its step could not test the criterion." if len(tested) == 1
                        else f"none of its {len(tested)} steps could test the criterion."))
    else:
        parts.append(f"No resolution can be given for the {ax}: none of its {len(tested)} steps gave a definite "
                     "verdict in every repeat.")
    if not r.monotone:
        passed_below = [e for e in r.resolved_g if e < max(failed)]
        parts.append(f"Caution: the verdicts are not monotone in the step size: the step of {fmt_g(max(failed))} "
                     f"failed where the smaller {_list(passed_below)} passed; the bracket uses the steps above the "
                     "largest failure.")
    if r.mixed_g:
        parts.append(f"At {_list(r.mixed_g)} the repeats disagreed (resolved in some, not in others); the worst "
                     "repeat decides, so these count as not resolved.")
    if r.inconclusive_g:
        n = len(r.inconclusive_g)
        parts.append(f"{_steps(n)} ({_list(r.inconclusive_g)}) {'was' if n == 1 else 'were'} inconclusive (the "
                     f"confidence interval of at least one repeat straddles the 50 % line) and "
                     f"{'is' if n == 1 else 'are'} not used.")
    if r.quantised_g:
        n = len(r.quantised_g)
        parts.append(f"{_steps(n)} ({_list(r.quantised_g)}) {'was' if n == 1 else 'were'} quantised: the output "
                     f"moves in steps of {fmt_g(r.lsb_g)} with too little noise to dither them, so where the input "
                     "sits on that grid can move a mean by more than its σ, the same in every repeat; one pose cannot "
                     "judge such a step (spread the starting points over one LSB, or use steps much larger than it).")
    if r.pooled_g:
        n = len(r.pooled_g)
        parts.append(f"{_steps(n)} ({_list(r.pooled_g)}) {'was' if n == 1 else 'were'} judged on the mean "
                     f"difference of {'its' if n == 1 else 'their'} repeats, whose starting points spread over one "
                     f"LSB of {fmt_g(r.lsb_g)} (`spread`): that mean is free of the rounding's pose-dependent error, "
                     "and its σ is the repeats' scatter with a Student-t factor.")
    noisy = [e for e in r.untestable_g if e not in r.degenerate_g]
    if noisy:
        parts.append(f"{_steps(len(noisy))} ({_list(noisy)}) {'was' if len(noisy) == 1 else 'were'} below the "
                     "noise of the dwell or without data: there the confidence interval is wider than half the "
                     "expected change, so neither a perfect nor a dead sensor could be told apart; a longer dwell "
                     "or a larger step is needed.")
    if r.degenerate_g:
        parts.append(f"{_steps(len(r.degenerate_g))} had a second-order expected increment at the pose (largest "
                     f"{fmt_g(max(r.degenerate_g))}), which cannot test any accelerometer.")
    s = " ".join(parts)
    if r.true_g is not None:
        s += f" The simulated IMU is configured with a resolution of {fmt_g(r.true_g)}"
        at_lower = r.lower_g is not None and abs(r.lower_g - r.true_g) <= 1e-3 * r.true_g
        if r.brackets_true is None:
            one = ((r.upper_g is not None and r.true_g <= r.upper_g)
                   or (r.lower_g is not None and r.true_g > r.lower_g))
            s += ("; no bracket could be formed to compare it with." if not (r.upper_g or r.lower_g)
                  else f", the largest step not resolved: {BORDERLINE}" if at_lower
                  else "; that is consistent with this one-sided result." if one
                  else "; this result CONTRADICTS it.")
        elif r.brackets_true:
            s += "; the bracket contains it."
        elif at_lower:
            s += f", the bracket's lower end: {BORDERLINE}"
        else:
            s += "; the bracket does NOT contain it."
    return s


_statement = statement  # the former name


def short_statement(axis: str, r: dict) -> str | None:
    """The one-line form of an axis' result (the summary's first lines, `tiltlab run`'s closing
    summary), from result.json's `resolution.<axis>` lists like `statement`; None when there is no
    bracket at all (the caller then says why, per group)."""
    lo, hi = r.get("lower_g"), r.get("upper_g")
    tested = sorted(set((r.get("resolved_g") or []) + (r.get("unresolved_g") or []) + (r.get("mixed_g") or [])
                        + (r.get("inconclusive_g") or []) + (r.get("untestable_g") or [])
                        + (r.get("quantised_g") or [])))
    if lo is not None and hi is not None:
        return f"{axis}: {fmt_g(lo)} < resolution ≤ {fmt_g(hi)}"
    if hi is not None:
        smaller = [e for e in tested if e < hi]
        why = ("smaller steps tested gave no definite failure" if smaller else "no smaller step was tested")
        return f"{axis}: resolution ≤ {fmt_g(hi)} ({why}; no lower limit)"
    if lo is not None:
        larger = [e for e in tested if e > lo]
        why = ("no step tested was resolved" if not r.get("resolved_g") else
               "no step above it was resolved" if larger else "no larger step was tested")
        return f"{axis}: resolution coarser than {fmt_g(lo)} ({why})"
    return None


# ------------------------------------------------------------------ a whole run

def analyse(run: Run | str | Path, samples: Samples | None = None, *, criterion: Criterion = Criterion(),
            station_rate: float | None = None, true_resolution_g: float | None = None,
            noise_models: dict | None = None, geometry=None) -> Analysis:
    """`geometry`: the station's chain with its declared table errors (Station.geometry), for the
    expected increments' budget; None, or a chain without declared errors: no budget."""
    if not isinstance(run, Run):
        run = read_run(run)
    if samples is None:
        samples = load_samples(run.path)
    rate = station_rate or samples.rate()
    superseded = {i for st in run.starts for i in (st.get("superseded_measurements") or [])}
    # its step was re-run by `tiltlab resume`: the re-run counts
    events = [ev for ev in run.measurements if ev.get("id") not in superseded]
    # All windows of all measurements in one batched pass (window_stats_many), up to the first
    # measurement whose windows are malformed; that one then raises below, in journal order.
    spans = []
    for ev in events:
        try:
            spans.append(design_weights(ev)[0])
        except (KeyError, TypeError, ValueError):
            break
    flat = window_stats_many(samples, [sp for s in spans for sp in s], rate)
    rows = budgets(geometry, events[:len(spans)])

    def measurements(data_sigma: dict | None, ramps: dict | None = None,
                     quantised: dict | None = None) -> list[MeasurementResult]:
        ms = []
        at = 0
        for i, ev in enumerate(events):
            try:
                if i < len(spans):
                    stats, at = flat[at : at + len(spans[i])], at + len(spans[i])
                else:
                    stats = None
                ms.append(analyse_measurement(ev, samples, rate, criterion, noise_models, stats, data_sigma, ramps,
                                              quantised, rows[i] if i < len(rows) else None))
            except (KeyError, TypeError, ValueError) as e:
                raise ValueError(f"journal measurement {ev.get('id')!r}: malformed ({e})") from None
        return ms

    ms = measurements(None)
    measured_axes = {a for m in ms for a in m.planned.axes}
    # a linear drift of the whole run (a thermal ramp) from the windows' slopes (reports/analysis/sigma/ramp.py):
    # a bias the same in every repeat, which their scatter cannot see, so it is corrected first
    ramp_checks = {a: ramp_check(ms, a, criterion.k_sigma, student_k) for a in AXES if a in measured_axes}
    ramps = {a: c for a, c in ramp_checks.items() if c.detected}
    if ramps:
        ms = measurements(None, ramps)
    # σ at the measurement's own time scale: the scatter of first-step repeats and the null differences
    # test the σ judged with
    # (reports/analysis/sigma/repeats.py); where it rejects it, every measurement of that axis is judged
    # again with the data's σ and a Student-t k (the windows' statistics are reused)
    checks = {a: scatter_check(ms, a, ramps.get(a)) for a in AXES if a in measured_axes}
    rejected = {a: c for a, c in checks.items() if c.rejected}
    # an undithered quantised output, from the data (reports/analysis/sigma/quantised.py)
    quant_checks = {a: quant_check(ms, samples, a, (noise_models or {}).get(a), rate) for a in AXES if a in measured_axes}
    quantised = {a: c for a, c in quant_checks.items() if c.quantised}
    if rejected or quantised:
        ms = measurements(rejected, ramps, quantised)
    groups = group_repeats(ms, quantised, criterion)
    resolution = {a: resolution_bracket(groups, a, true_resolution_g, quant_checks[a].lsb_g)
                  for a in AXES if a in measured_axes}
    incomplete = _incomplete_windows(run)
    named = [w for w in run.windows
             if w.get("measurement") is None and w.get("t0") is not None and w.get("t1") is not None]
    named_stats = window_stats_many(samples, [(float(w["t0"]), float(w["t1"])) for w in named], rate)
    sampled = [{"step": w.get("step"), "name": w.get("phase"), "stats": st} for w, st in zip(named, named_stats)]

    return Analysis(ms, groups, resolution, criterion, incomplete=incomplete, sampled=sampled,
                    notes=list(samples.notes) + list(run.notes), sample_rate=rate, n_samples=len(samples),
                    samples_source=samples.source, noise=analyse_windows(samples, run.windows, rate),
                    gyro_noise=analyse_gyro_noise(samples, run.windows, rate),
                    sigma_checks=checks, ramp_checks=ramp_checks, quant_checks=quant_checks)


def budgets(geometry, events: list[dict]) -> list[dict | None]:
    """Per measurement event, its expected increments' budget as result.json gives it
    (engine/model/table_errors/budget.py), all in one evaluation of the model; Nones without declared errors."""
    if geometry is None or geometry.errors is None or not geometry.errors.declared or not events:
        return [None] * len(events)
    def rad(ev, key):
        src = ev.get(key) or {}
        return [math.radians(float(src.get(f, 0.0))) for f in FRAMES]
    scale = []
    for ev in events:  # the reference's share of one draw of the start pose (budget.budget)
        w = design_weights(ev)[1]
        scale.append(math.hypot(w[0], w[2]) if len(w) > 2 else 1.0)
    b = table_budget(geometry, np.array([rad(ev, "pose_deg") for ev in events]),
                     np.array([rad(ev, "move_deg") for ev in events]), np.array(scale))
    out = []
    for i in range(len(events)):
        def per_axis(arr):
            return {a: float(arr[i, j]) for j, a in enumerate(AXES)}
        out.append({"terms_g": {k: per_axis(v) for k, v in b.terms_g.items()},
                    "second_order_g": per_axis(b.second_order_g), "combined_g": per_axis(b.combined_g),
                    "dominant": {a: b.dominant(i, j) for j, a in enumerate(AXES)}})
    return out


def _incomplete_windows(run: Run) -> list[dict]:
    """`window` events of measurements that have no `measurement` event (cut off by a fault or kill)."""
    done = {e.get("id") for e in run.measurements}
    return [{k: w.get(k) for k in ("step", "measurement", "repeat", "phase", "t0", "t1")}
            for w in run.windows
            if w.get("phase") in ("before", "after", "back") and w.get("measurement") not in done]


def smoothed_series(samples: Samples, m: MeasurementResult, axis: str, tau_s: float | None = None,
                    margin_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(t, raw, smoothed, tau) over a measurement's span: the paper's "primary smoothing sequence".

    Reading of the paper (IV, Fig. 4/5): "一次平滑" — first-order smoothing — is single exponential
    smoothing; the green dashed line follows the raw output with a lag while the red lines are the
    window means. τ defaults to 1/20 of the sampling window (at least 5 samples), long enough to show the
    step through the noise and short against the window so the step stays visible.
    """
    sl, tau_s, alpha, k = smoothing_of(samples, m, tau_s, margin_s)
    t = np.asarray(samples.t[sl], dtype=np.float64)
    x = np.asarray(samples.accel[sl, AXES.index(axis)], dtype=np.float64)
    s0 = float(x[:k].mean()) if x.shape[0] else None
    return t, x, exponential_smoothing(x, alpha, s0=s0), tau_s


def smoothing_of(samples: Samples, m: MeasurementResult, tau_s: float | None = None, margin_s: float = 0.0
                 ) -> tuple[slice, float, float, int]:
    """(rows, τ, α, k) of `smoothed_series`: the measurement's span as rows of the samples, the
    smoothing's time constant and factor, and the first k samples whose mean starts it — shared with
    the figures, which read the span in blocks (reports/render/series/stream.py)."""
    t0 = (m.t_start or 0.0) - margin_s
    t1 = (m.t_end or 0.0) + margin_s
    sl = samples.window(t0, t1)
    n = sl.stop - sl.start
    rate = samples.rate() or 1.0
    if tau_s is None:
        w = m.before.t1 - m.before.t0 if m.before else 1.0
        tau_s = max(w / 20.0, 5.0 / rate)
    alpha = 1.0 - math.exp(-1.0 / (rate * tau_s))
    # Start from the mean of the first τ, not from one noisy sample, so the curve has no start-up tail.
    k = max(1, min(n, int(round(tau_s * rate))))
    return sl, tau_s, alpha, k
