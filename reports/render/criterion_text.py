"""The criterion as a reader meets it in the report: in plain words with this run's numbers first, the
statistics behind it second (typeset: MathML in report.html, Unicode in report.md).

Built from result.json alone (its `criterion` and `measurements`), so `tiltlab report` on an old run
folder says the same as the run did. The words describe the rule of reports/analysis/measurements.py and
engine/model/criteria.py; the numbers are the run's.
"""

from __future__ import annotations

from tiltlab.reports.analysis.difference import DEFINITION
from tiltlab.reports.analysis.measurements import AXES, fmt_g


def _readings(result: dict) -> list[tuple[dict, str]]:
    return [(m, a) for m in result.get("measurements") or [] for a in AXES if a in (m.get("verdict") or {})]


def example(result: dict) -> tuple[dict, str] | None:
    """The reading that shows the rule best: the smallest resolved step, else the largest unresolved
    one, else None (no reading with a definite verdict)."""
    rs = [(m, a) for m, a in _readings(result) if m["expected_g"].get(a) and m["sigma_g"].get(a) is not None
          and m["difference_g"].get(a) is not None]
    res = [r for r in rs if r[0]["verdict"][r[1]] == "resolved"]
    if res:
        return min(res, key=lambda r: abs(r[0]["expected_g"][r[1]]))
    unres = [r for r in rs if r[0]["verdict"][r[1]] == "unresolved"]
    if unres:
        return max(unres, key=lambda r: abs(r[0]["expected_g"][r[1]]))
    return None


def plain(result: dict) -> list[str]:
    """The criterion in plain words, then what it meant in this run (sentences)."""
    c = result["criterion"]
    f, k = c["fraction"], c["k_sigma"]
    out = [f"A step counts as resolved when the accelerometer's output changed by at least {f:.0%} of the change "
           f"the model expects for that step (IEEE 1293), by a margin that noise cannot explain: the observed "
           f"change less {k:g} standard errors must still reach {f:.0%}. If even the change plus {k:g} standard "
           "errors falls short, the step is not resolved; in between, the measurement cannot tell (inconclusive). "
           f"A step so small that {k:g} standard errors exceed half of it cannot test the rule at all (below the "
           "noise)."]
    sig = [m["sigma_g"][a] for m, a in _readings(result) if m["sigma_g"].get(a)]
    if sig:
        lo, hi = min(sig), max(sig)
        span = fmt_g(lo) if fmt_g(lo) == fmt_g(hi) else f"{fmt_g(lo)} to {fmt_g(hi)}"
        out.append(f"In this run the standard error of a measured change was {span}.")
    ex = example(result)
    if ex is not None:
        m, a = ex
        e, d, s = abs(m["expected_g"][a]), m["difference_g"][a], m["sigma_g"][a]
        d = d if m["expected_g"][a] >= 0 else -d
        kk = (m.get("k_used") or {}).get(a) or k
        v = m["verdict"][a]
        if v == "resolved":
            test = f"{fmt_g(d)} − {kk:.3g} × {fmt_g(s)} = {fmt_g(d - kk * s)}, at least {fmt_g(f * e)}"
        else:
            test = f"{fmt_g(d)} + {kk:.3g} × {fmt_g(s)} = {fmt_g(d + kk * s)}, less than {fmt_g(f * e)}"
        label = f" “{m['label']}”" if m.get("label") else ""
        out.append(f"For example, measurement #{m['id']}{label} ({a} axis) expected {fmt_g(e)} and observed "
                   f"{fmt_g(d)}: {test} ({f:.0%} of the expected change), so it is {v.replace('unresolved', 'not resolved')}.")
    elif _readings(result):
        out.append("No reading of this run had a definite verdict: see each axis below for why.")
    return out


# The statistics, one formula a line: (MathML, Unicode text, what it says).
FORMULAS = [
    ("<mi>d</mi><mo>=</mo><mi>Δ</mi><mo>·</mo><mi>sgn</mi><mo>(</mo><mi>e</mi><mo>)</mo>",
     "d = Δ · sgn(e)",
     f"the observed change Δ ({DEFINITION}), projected on the sign of the expected increment e"),
    ("<mi>d</mi><mo>−</mo><mi>k</mi><mi>σ</mi><mo>≥</mo><mi>f</mi><mo>·</mo><mo>|</mo><mi>e</mi><mo>|</mo>",
     "d − kσ ≥ f·|e|",
     "resolved; unresolved when d + kσ < f·|e|; inconclusive otherwise"),
    ("<msup><mi>σ</mi><mn>2</mn></msup><mo>=</mo><msubsup><mo>∫</mo><mn>0</mn><mi>∞</mi></msubsup>"
     "<mi>S</mi><mo>(</mo><mi>f</mi><mo>)</mo><mo>·</mo><msup><mrow><mo>|</mo><mi>H</mi><mo>(</mo><mi>f</mi><mo>)</mo>"
     "<mo>|</mo></mrow><mn>2</mn></msup><mo>d</mo><mi>f</mi>",
     "σ² = ∫₀^∞ S(f)·|H(f)|² df",
     "the standard error of the estimate from the station's noise model: S its one-sided power spectral "
     "density (white noise, bias instability, random walk), H the estimate's response over its windows"),
    ("<msubsup><mi>σ</mi><mtext>w</mtext><mn>2</mn></msubsup><mo>=</mo><msubsup><mi>σ</mi><mtext>b</mtext><mn>2</mn></msubsup>"
     "<mo>+</mo><msubsup><mi>σ</mi><mtext>a</mtext><mn>2</mn></msubsup>",
     "σ_w² = σ_b² + σ_a²",
     "the cross-check from the samples: σ of the before and after means by automated blocking (Flyvbjerg "
     "and Petersen 1989, Jonsson 2018), never less than an AR(1) fit gives; used instead of the model's σ when "
     "it exceeds it by more than 1.5 times (the run was noisier than the model; noted) or when the station has "
     "no noise model"),
    ("<mi>ν</mi><mo>=</mo><mfrac><msup><mrow><mo>(</mo><msubsup><mi>σ</mi><mtext>b</mtext><mn>2</mn></msubsup>"
     "<mo>+</mo><msubsup><mi>σ</mi><mtext>a</mtext><mn>2</mn></msubsup><mo>)</mo></mrow><mn>2</mn></msup>"
     "<mrow><msubsup><mi>σ</mi><mtext>b</mtext><mn>4</mn></msubsup><mo>/</mo><msub><mi>ν</mi><mtext>b</mtext></msub>"
     "<mo>+</mo><msubsup><mi>σ</mi><mtext>a</mtext><mn>4</mn></msubsup><mo>/</mo><msub><mi>ν</mi><mtext>a</mtext></msub></mrow></mfrac>",
     "ν = (σ_b² + σ_a²)² / (σ_b⁴/ν_b + σ_a⁴/ν_a)",
     "the degrees of freedom of the windows' σ (Welch–Satterthwaite; ν_b, ν_a: the blocks of each window "
     "less one); where they are few, k becomes the Student-t quantile of the same one-sided confidence"),
    ("<mi>k</mi><mi>σ</mi><mo>≥</mo><mo>max</mo><mo>(</mo><mi>f</mi><mo>,</mo><mn>1</mn><mo>−</mo><mi>f</mi><mo>)</mo>"
     "<mo>·</mo><mo>|</mo><mi>e</mi><mo>|</mo>",
     "kσ ≥ max(f, 1 − f)·|e|",
     "below the noise: neither a perfect sensor (d = |e|) nor a dead one (d = 0) could leave the interval on "
     "one side of f·|e|"),
]


def constants(result: dict) -> str:
    c = result["criterion"]
    return (f"Here f = {c['fraction']:g} and k = {c['k_sigma']:g}; an expected increment below "
            f"{fmt_g(c['degenerate_g'])} is second-order at its pose and not judged (degenerate); a window with "
            f"fewer than {c['min_coverage']:.0%} of its samples has no data.")


__all__ = ["plain", "example", "FORMULAS", "constants"]
