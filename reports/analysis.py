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
rests on few blocks, see `student_k`). `resolved` in result.json is true only for the first. σ is that of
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

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tiltlab.engine.criteria import FRACTION, K_SIGMA, MIN_COVERAGE, decidable, window_has_data
from tiltlab.engine.signals import AXES
from tiltlab.engine.windows import expected_samples, lost_samples

from .journal import Run, read_run
from .samples import Samples, load_samples
from .stats import ar1_sem_columns, blocking_sem_columns, exponential_smoothing

# An expected increment below this cannot test any accelerometer (the paper's steps 5 and 7 give its
# measured axes ~1e-10 g); such an axis is reported as degenerate, not judged.
DEGENERATE_G = 1e-9


@dataclass
class Criterion:
    fraction: float = FRACTION
    k_sigma: float = K_SIGMA
    degenerate_g: float = DEGENERATE_G
    min_coverage: float = MIN_COVERAGE


@dataclass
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


@dataclass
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
    verdict: str  # resolved | unresolved | inconclusive | below-noise | degenerate | no-data | not-measured
    resolved: bool
    note: str = ""
    k_used: float | None = None  # the k of the bounds: k_sigma, widened for σ of few degrees of freedom


@dataclass
class MeasurementResult:
    id: int
    step: int | None
    line: int | None
    label: str | None
    repeat: int
    axes: list[str]
    pose_deg: dict
    move_deg: dict
    before: WindowStats | None
    after: WindowStats | None
    results: dict[str, AxisResult]
    t_start: float | None = None  # before.t0
    t_end: float | None = None  # after.t1

    def field(self, name: str, axes=AXES) -> dict:
        return {a: getattr(self.results[a], name) for a in axes if a in self.results}


@dataclass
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
    verdict: str  # the common verdict of all repeats, or `mixed`


@dataclass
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


@dataclass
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
    untestable_g: list[float] = field(default_factory=list)  # below-noise or degenerate steps
    degenerate_g: list[float] = field(default_factory=list)  # the second-order ones among them


@dataclass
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


# ------------------------------------------------------------------ windows and verdicts

def student_k(k: float, dof: float | None) -> float:
    """The Student-t quantile with the one-sided confidence of a normal k (k = 3: 99.865 %) for `dof`
    degrees of freedom (Abramowitz & Stegun 26.7.5, to 4th order; within ~1 % for dof >= 7).

    A window whose noise is correlated over long stretches leaves blocking few blocks, so its σ is itself
    uncertain; widening k by the t quantile keeps the verdict's confidence what it claims."""
    if dof is None or not math.isfinite(dof) or dof > 1e6:
        return k
    v = max(float(dof), 1.0)
    x = k
    g1 = (x ** 3 + x) / 4
    g2 = (5 * x ** 5 + 16 * x ** 3 + 3 * x) / 96
    g3 = (3 * x ** 7 + 19 * x ** 5 + 17 * x ** 3 - 15 * x) / 384
    g4 = (79 * x ** 9 + 776 * x ** 7 + 1482 * x ** 5 - 1920 * x ** 3 - 945 * x) / 92160
    return x + g1 / v + g2 / v ** 2 + g3 / v ** 3 + g4 / v ** 4


def welch_dof(s1: float, n1: float, s2: float, n2: float) -> float | None:
    """Welch–Satterthwaite degrees of freedom of sqrt(s1² + s2²) with n1, n2 degrees of freedom each."""
    num = (s1 * s1 + s2 * s2) ** 2
    den = (s1 ** 4 / n1 if n1 > 0 else 0.0) + (s2 ** 4 / n2 if n2 > 0 else 0.0)
    if num == 0.0 or den == 0.0:
        return None
    return num / den


def window_missing(samples: Samples, sl: slice, t0: float, t1: float, rate: float | None) -> int:
    """Samples lost from the window [t0, t1] (the samples `sl`), by the one accounting the runtime
    uses too (engine/windows.py lost_samples): a hardware window whose mapped sample times jitter by
    a fraction of a period holds one sample more or fewer without a loss (docs/run-folder.md), and
    every lost frame still shows as a seq gap."""
    n = sl.stop - sl.start
    t0_us, t1_us = int(round(t0 * 1e6)), int(round(t1 * 1e6))
    if n == 0:
        return expected_samples((t1_us - t0_us) / 1e6, rate) if rate else 0
    seq = samples.seq
    return lost_samples(np.asarray(seq[sl]), int(round(float(samples.t[sl.start]) * 1e6)),
                        int(round(float(samples.t[sl.stop - 1]) * 1e6)),
                        int(seq[sl.start - 1]) if sl.start > 0 else None,
                        int(seq[sl.stop]) if sl.stop < len(samples) else None, t0_us, t1_us, rate)


def window_stats(samples: Samples, t0: float, t1: float, rate: float | None) -> WindowStats:
    sl = samples.window(t0, t1)
    n = sl.stop - sl.start
    missing = window_missing(samples, sl, t0, t1, rate)
    expected_n = n + missing if (rate or missing) else None
    mean, sigma, block, drift = {}, {}, {}, {}
    if n:
        rows = np.array(np.asarray(samples.accel[sl], dtype=np.float64).T, order="C")  # (3, n), one copy
        t = np.asarray(samples.t[sl], dtype=np.float64)
        tc = t - t.mean()
        denom = float(np.dot(tc, tc))
        means = rows.mean(axis=1)
        rows -= means[:, None]
        sems, blocks = blocking_sem_columns(rows, rows=True)
        # The larger of blocking and an AR(1) fit (stats.py: blocking is optimistic in windows of few
        # correlation times); `block` then records the AR(1)'s samples per independent one.
        ar_sems, n_eff = ar1_sem_columns(rows, rows=True)
        use_ar = np.nan_to_num(ar_sems, nan=0.0) > np.nan_to_num(sems, nan=0.0)
        sems = np.where(use_ar, ar_sems, sems)
        blocks = np.where(use_ar, np.maximum(1, np.round(n / np.maximum(n_eff, 1.0))).astype(int), blocks)
        slopes = (rows @ tc) / denom if denom > 0 else [None] * 3
        for k, axis in enumerate(AXES):
            mean[axis] = float(means[k])
            sigma[axis] = None if math.isnan(sems[k]) else float(sems[k])
            block[axis] = int(blocks[k])
            drift[axis] = None if slopes[k] is None else float(slopes[k])
    else:
        for axis in AXES:
            mean[axis] = sigma[axis] = drift[axis] = None
            block[axis] = 0
    return WindowStats(t0, t1, n, expected_n, missing, mean, sigma, block, drift)


def judge(difference: float | None, expected: float | None, sigma: float | None,
          criterion: Criterion = Criterion(), dof: float | None = None
          ) -> tuple[str, float | None, float | None, float | None, str]:
    """(verdict, ratio, ratio_low, ratio_high, note) of one axis of one measurement; `dof` is the
    degrees of freedom of σ (None: known well enough, k is used as it is)."""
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
    lo = (d - ks) / abs(expected)
    hi = (d + ks) / abs(expected)
    f = criterion.fraction
    # engine/criteria.py's rule, the one `tiltlab check` applies before the run (W452)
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
    else:
        verdict = "inconclusive"
        need = k * sigma / abs(d - criterion.fraction * abs(expected)) if d != criterion.fraction * abs(expected) else math.inf
        note = (note + "; " if note else "") + (
            f"the {k:.3g}σ interval of the ratio [{lo:.3f}, {hi:.3f}] straddles {criterion.fraction:g}"
            + (f"; about {need ** 2:.1f}× the dwell would decide it" if math.isfinite(need) else ""))
    return verdict, ratio, lo, hi, note


def axis_from_means(axis: str, measured: bool, before: float | None, after: float | None,
                    expected: float | None, sigma: float | None, criterion: Criterion = Criterion(),
                    note: str = "", dof: float | None = None) -> AxisResult:
    """One axis of one measurement from its two means — the step shared by run folders and by the
    paper's tables (which give only the means)."""
    diff = after - before if before is not None and after is not None else None
    if not measured:
        ratio = diff / expected if diff is not None and expected and abs(expected) >= criterion.degenerate_g else None
        return AxisResult(axis, False, before, after, diff, expected, ratio, sigma, None, None,
                          "not-measured", False, note)
    verdict, ratio, lo, hi, why = judge(diff, expected, sigma, criterion, dof)
    return AxisResult(axis, True, before, after, diff, expected, ratio, sigma, lo, hi, verdict,
                      verdict == "resolved", "; ".join(x for x in (note, why) if x),
                      student_k(criterion.k_sigma, dof) if sigma else None)


def analyse_measurement(ev: dict, samples: Samples, rate: float | None,
                        criterion: Criterion = Criterion()) -> MeasurementResult:
    b0, b1 = ev["before"]
    a0, a1 = ev["after"]
    wb = window_stats(samples, float(b0), float(b1), rate)
    wa = window_stats(samples, float(a0), float(a1), rate)
    axes = list(ev.get("axes") or [])
    expected = ev.get("expected_g") or {}
    results = {}
    for axis in AXES:
        measured = axis in axes
        short = [w for w in (wb, wa) if not window_has_data(w.n, w.missing, criterion.min_coverage)]
        if short:
            what = ", ".join(f"{'before' if w is wb else 'after'} window has {w.n} of {w.expected_n or '?'} samples"
                             for w in short)
            results[axis] = AxisResult(axis, measured, wb.mean_g[axis], wa.mean_g[axis], None,
                                       _f(expected.get(axis)), None, None, None, None,
                                       "no-data" if measured else "not-measured", False, what)
            continue
        sb, sa = wb.sigma_g[axis], wa.sigma_g[axis]
        sigma = math.hypot(sb, sa) if sb is not None and sa is not None else None
        dof = None
        if sigma:
            # blocks at the chosen level, less one, per window; combined by Welch–Satterthwaite
            nb = max(wb.n // max(wb.block[axis], 1) - 1, 1)
            na = max(wa.n // max(wa.block[axis], 1) - 1, 1)
            dof = welch_dof(sb, nb, sa, na)
        note = ""
        if wb.missing or wa.missing:
            note = f"{wb.missing + wa.missing} samples missing from the windows"
        results[axis] = axis_from_means(axis, measured, wb.mean_g[axis], wa.mean_g[axis],
                                        _f(expected.get(axis)), sigma, criterion, note, dof)
    return MeasurementResult(
        id=int(ev.get("id", 0)), step=ev.get("step"), line=ev.get("line"), label=ev.get("label"),
        repeat=int(ev.get("repeat", 1)), axes=axes, pose_deg=dict(ev.get("pose_deg") or {}),
        move_deg=dict(ev.get("move_deg") or {}), before=wb, after=wa, results=results,
        t_start=float(b0), t_end=float(a1),
    )


def _f(v) -> float | None:
    return None if v is None else float(v)


# ------------------------------------------------------------------ repeats and staircase

def _key(m: MeasurementResult) -> str:
    def r(d):
        return ",".join(f"{k}={float(v):.9f}" for k, v in sorted(d.items()))
    return f"{m.step}|{m.line}|{m.label}|{r(m.move_deg)}|{','.join(m.axes)}"


def group_repeats(measurements: list[MeasurementResult]) -> list[Group]:
    """The repeats of one `measure` (repeat 1, 2, … in a row, same step, line and move) form a group;
    its pose is that of repeat 1 (a measure without `return` steps on from where the last one ended)."""
    groups: dict[str, Group] = {}
    members: dict[str, list[MeasurementResult]] = {}
    current = None
    for m in measurements:
        k = _key(m)
        if current is None or m.repeat <= 1 or not current.startswith(k + "#"):
            current = f"{k}#{len(groups)}"
            groups[current] = Group(current, m.step, m.line, m.label, m.pose_deg, m.move_deg, list(m.axes), [], {})
            members[current] = []
        groups[current].measurement_ids.append(m.id)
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
                expected_g=float(np.mean(exp)) if exp else None,
                mean_difference_g=float(np.mean(diffs)) if diffs else None,
                spread_g=float(np.std(diffs, ddof=1)) if len(diffs) >= 2 else None,
                sigma_mean_g=float(math.sqrt(sum(s * s for s in sig)) / len(sig)) if sig and len(sig) == len(diffs) else None,
                mean_ratio=float(np.mean(ratios)) if ratios else None,
                min_ratio=float(min(ratios)) if ratios else None,
                max_ratio=float(max(ratios)) if ratios else None,
                verdicts=verdicts,
                verdict=group_verdict(verdicts),
            )
    return list(groups.values())


def group_verdict(verdicts: list[str]) -> str:
    """The verdict of a repeat group: the definite verdict (resolved / unresolved) its repeats agree on,
    `mixed` when definite verdicts conflict (e.g. hysteresis: a first step after a slew loses r/2 of the
    dead band, later repeats that step back and forth lose r), and otherwise the common indefinite verdict
    (`inconclusive` when those differ). An inconclusive repeat carries no evidence either way, so it
    does not veto the others."""
    definite = {v for v in verdicts if v in ("resolved", "unresolved")}
    if len(definite) == 1:
        return definite.pop()
    if definite:
        return "mixed"
    rest = set(verdicts)
    return rest.pop() if len(rest) == 1 else "inconclusive"


def resolution_bracket(groups: list[Group], axis: str, true_g: float | None = None) -> AxisResolution:
    res, unres, inc, untestable, degenerate = [], [], [], [], []
    for g in groups:
        if axis not in g.axes:
            continue
        ga = g.per_axis[axis]
        if ga.expected_g is None:
            continue
        e = abs(ga.expected_g)
        if ga.verdict == "resolved":
            res.append(e)
        elif ga.verdict == "unresolved":
            unres.append(e)
        elif ga.verdict in ("inconclusive", "mixed"):
            inc.append(e)
        elif ga.verdict in ("below-noise", "degenerate"):
            untestable.append(e)
            if ga.verdict == "degenerate":
                degenerate.append(e)
    res, unres, inc = sorted(res), sorted(unres), sorted(inc)
    top_unres = max(unres) if unres else None
    above = [e for e in res if top_unres is None or e > top_unres]
    upper = min(above) if above else None
    below = [e for e in unres if upper is None or e < upper]
    lower = max(below) if below else None
    monotone = not (res and unres and min(res) < max(unres))
    out = AxisResolution(axis, lower, upper, res, unres, inc, monotone, "", untestable_g=sorted(untestable),
                         degenerate_g=sorted(degenerate))
    if true_g is not None and true_g > 0:
        out.true_g = true_g
        if upper is not None and lower is not None:
            out.brackets_true = lower < true_g <= upper
    out.statement = _statement(out)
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


def _statement(r: AxisResolution) -> str:
    ax = f"{r.axis} axis"
    decided = len(r.resolved_g) + len(r.unresolved_g)
    tested = decided + len(r.inconclusive_g) + len(r.untestable_g)
    if tested == 0:
        return f"The {ax} was not measured."
    if r.upper_g is not None and r.lower_g is not None:
        s = (f"The {ax} resolution lies between {fmt_g(r.lower_g)} and {fmt_g(r.upper_g)}: the accelerometer "
             f"followed an input step of {fmt_g(r.upper_g)} with at least half the expected output change, "
             f"and did not follow one of {fmt_g(r.lower_g)}.")
    elif r.upper_g is not None:
        s = (f"The {ax} resolution is {fmt_g(r.upper_g)} or better: every step tested, down to "
             f"{fmt_g(r.upper_g)}, produced at least half the expected output change. No smaller step was "
             "tested, so no lower limit can be given.")
    elif r.lower_g is not None:
        s = (f"The {ax} resolution is coarser than {fmt_g(r.lower_g)}: no step tested, up to "
             f"{fmt_g(r.lower_g)}, produced half the expected output change.")
    elif len(r.untestable_g) == tested:
        s = (f"No resolution can be given for the {ax}: "
             + ("its step could not test the criterion." if tested == 1 else f"none of its {tested} steps could test the criterion."))
    else:
        s = f"No resolution can be given for the {ax}: none of its {tested} steps gave a definite verdict."
    if not r.monotone:
        s += (" Caution: the verdicts are not monotone in the step size (a larger step failed where a "
              "smaller one passed); the bracket uses the steps above the largest failure.")
    if r.inconclusive_g:
        n = len(r.inconclusive_g)
        s += (f" {_steps(n)} {'was' if n == 1 else 'were'} inconclusive (the confidence interval straddles the "
              f"50 % line, or repeats disagreed) and {'is' if n == 1 else 'are'} not used.")
    noisy = [e for e in r.untestable_g if e not in r.degenerate_g]
    if noisy:
        s += (f" {_steps(len(noisy))} {'was' if len(noisy) == 1 else 'were'} below the noise of the dwell "
              f"(largest {fmt_g(max(noisy))}): there the "
              "confidence interval is wider than half the expected change, so neither a perfect nor a dead "
              "sensor could be told apart; a longer dwell or a larger step is needed.")
    if r.degenerate_g:
        s += (f" {_steps(len(r.degenerate_g))} had a second-order expected increment at the pose (largest "
              f"{fmt_g(max(r.degenerate_g))}), which cannot test any accelerometer.")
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


# ------------------------------------------------------------------ a whole run

def analyse(run: Run | str | Path, samples: Samples | None = None, *, criterion: Criterion = Criterion(),
            station_rate: float | None = None, true_resolution_g: float | None = None) -> Analysis:
    if not isinstance(run, Run):
        run = read_run(run)
    if samples is None:
        samples = load_samples(run.path)
    rate = station_rate or samples.rate()
    superseded = {i for st in run.starts for i in (st.get("superseded_measurements") or [])}
    ms = []
    for ev in run.measurements:
        if ev.get("id") in superseded:  # its step was re-run by `tiltlab resume`: the re-run counts
            continue
        try:
            ms.append(analyse_measurement(ev, samples, rate, criterion))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"journal measurement {ev.get('id')!r}: malformed ({e})") from None
    groups = group_repeats(ms)
    measured_axes = {a for m in ms for a in m.axes}
    resolution = {a: resolution_bracket(groups, a, true_resolution_g) for a in AXES if a in measured_axes}
    incomplete = _incomplete_windows(run)
    sampled = [{"step": w.get("step"), "name": w.get("phase"),
                "stats": window_stats(samples, float(w["t0"]), float(w["t1"]), rate)}
               for w in run.windows
               if w.get("measurement") is None and w.get("t0") is not None and w.get("t1") is not None]
    return Analysis(ms, groups, resolution, criterion, incomplete=incomplete, sampled=sampled,
                    notes=list(samples.notes) + list(run.notes), sample_rate=rate, n_samples=len(samples),
                    samples_source=samples.source)


def _incomplete_windows(run: Run) -> list[dict]:
    """`window` events of measurements that have no `measurement` event (cut off by a fault or kill)."""
    done = {e.get("id") for e in run.measurements}
    return [{k: w.get(k) for k in ("step", "measurement", "repeat", "phase", "t0", "t1")}
            for w in run.windows
            if w.get("phase") in ("before", "after") and w.get("measurement") not in done]


def smoothed_series(samples: Samples, m: MeasurementResult, axis: str, tau_s: float | None = None,
                    margin_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(t, raw, smoothed, tau) over a measurement's span: the paper's "primary smoothing sequence".

    Reading of the paper (IV, Fig. 4/5): "一次平滑" — first-order smoothing — is single exponential
    smoothing; the green dashed line follows the raw output with a lag while the red lines are the
    window means. τ defaults to 1/20 of the sampling window (at least 5 samples), long enough to show the
    step through the noise and short against the window so the step stays visible.
    """
    t0 = (m.t_start or 0.0) - margin_s
    t1 = (m.t_end or 0.0) + margin_s
    sl = samples.window(t0, t1)
    t = np.asarray(samples.t[sl], dtype=np.float64)
    x = np.asarray(samples.accel[sl, AXES.index(axis)], dtype=np.float64)
    rate = samples.rate() or 1.0
    if tau_s is None:
        w = m.before.t1 - m.before.t0 if m.before else 1.0
        tau_s = max(w / 20.0, 5.0 / rate)
    alpha = 1.0 - math.exp(-1.0 / (rate * tau_s))
    # Start from the mean of the first τ, not from one noisy sample, so the curve has no start-up tail.
    k = max(1, min(x.shape[0], int(round(tau_s * rate))))
    s0 = float(x[:k].mean()) if x.shape[0] else None
    return t, x, exponential_smoothing(x, alpha, s0=s0), tau_s
