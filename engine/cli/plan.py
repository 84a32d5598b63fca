"""`tiltlab plan`: a resolution procedure written from the question, with its operating characteristic.

    tiltlab plan --station procedures/stations/paper.yaml --resolution 10ug -o plan.yaml

writes plan.yaml (an ordinary procedure: `tiltlab check` it, `tiltlab run` it) and prints, per axis,
the probability of each verdict at each rung and of the bracket containing the truth, for a grid of
true resolutions (docs/planning.md). `--verify N` then runs the written file N times on the station's
simulation and prints the observed frequencies beside the predicted ones.

Exit codes: 0 written, 1 bad input (an unknown axis, a resolution without an acceleration unit, a bad
station file) or no plan reaches the confidence (within the budget), 2 usage error.
"""

from __future__ import annotations

import math
import sys

import click

from tiltlab.engine.base import strict_json as jsonout
from tiltlab.engine.cli.main import report_errors
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.signals import AXES


def _fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(1)


def _axes(text: str) -> tuple[str, ...]:
    names = [a.strip() for a in text.split(",") if a.strip()]
    if not names:
        _fail("--axes: give at least one of x, y, z (e.g. --axes x,y,z)")
    for a in names:
        if a not in AXES:
            hint = u.suggest(a, AXES)
            _fail(f"--axes: unknown axis {a!r}; axes are x, y, z" + (f" ({hint})" if hint else ""))
    if len(set(names)) != len(names):
        _fail("--axes: an axis is named twice")
    return tuple(a for a in AXES if a in names)


def _quantity(text: str, dim, what: str, example: str):
    try:
        return u.parse_quantity(text, dim, what=what)
    except u.UnitError as e:
        _fail(f"{what} {text!r}: {e}" + (f" ({e.hint})" if e.hint else "") + f"; e.g. {what} {example}")
    raise AssertionError  # not reached: _fail exits


@click.command(name="plan")
@click.option("--station", "station_path", required=True, type=click.Path(dir_okay=False), help="Station YAML file.")
@click.option("--resolution", "resolution_text", required=True, help="The resolution asked about, e.g. 10ug.")
@click.option("--axes", "axes_text", default="x,y,z", show_default=True, help="The axes to measure, e.g. x,y or z.")
@click.option("--confidence", type=float, default=0.95, show_default=True,
              help="Per axis: the probability that every rung gives the verdict the asked resolution implies.")
@click.option("--budget", "budget_text", default=None, help="The longest station time allowed, e.g. 1h (default: none).")
@click.option("--design", type=click.Choice(["auto", "before-after", "before-after-back"]), default="auto",
              show_default=True, help="The measurements' design; auto takes the one of less expected station time.")
@click.option("-o", "--output", "out_path", required=True, type=click.Path(dir_okay=False), help="The procedure file to write.")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
@click.option("--verify", "verify_runs", type=click.IntRange(0, 10000), default=0,
              help="Run the written plan N times on the station's simulation (seeds 0..N-1) and compare.")
@report_errors
def command(station_path, resolution_text, axes_text, confidence, budget_text, design, out_path, fmt, verify_runs):
    """Write a resolution procedure from the question and print its operating characteristic.

    Per axis: poses inside the effective ranges where the axis gets first-order increments, a ladder
    of rungs around --resolution, `approach: true` and the design, and the dwell and repeats of each
    rung chosen from the station's noise model for the least station time at which every rung gives
    the verdict the asked resolution implies with probability --confidence. The file's comments say
    why each number is what it is; `tiltlab check` accepts it.

    \b
    Example:
      tiltlab plan --station procedures/stations/paper.yaml --resolution 10ug -o plan.yaml
      tiltlab plan --station procedures/stations/paper.yaml --resolution 10ug --axes z \\
          -o plan-z.yaml --format json --verify 12

    Exit codes: 0 written, 1 bad input or no plan reaches the confidence, 2 usage error.
    """
    axes = _axes(axes_text)
    value = u.in_g(_quantity(resolution_text, u.ACCELERATION, "--resolution", "10ug"))
    budget = _quantity(budget_text, u.TIME, "--budget", "1h").value if budget_text is not None else None
    if not (0.0 < confidence < 1.0):
        _fail("--confidence must lie between 0 and 1, e.g. 0.95")
    if not (value > 0 and math.isfinite(value)):
        _fail("--resolution must be positive")
    if budget is not None and not budget > 0:
        _fail("--budget must be positive")
    if not out_path.lower().endswith((".yaml", ".yml")):
        _fail(f"-o {out_path}: a procedure file is named *.yaml or *.yml")

    # start-up: the model (numpy), the checker and the simulator only once the arguments are good
    from tiltlab.engine.app.plan.build import PlanFailed, Request, make_plan, oc_table, plan_json

    words = ["tiltlab plan", f"--station {station_path}", f"--resolution {resolution_text}", f"--axes {','.join(axes)}",
             f"--confidence {confidence:g}", f"--design {design}"] + ([f"--budget {budget_text}"] if budget_text else [])
    req = Request(station_path, value, axes, confidence, budget, design, out_path, " ".join(words))
    try:
        plan = make_plan(req)
    except PlanFailed as e:
        _fail(str(e))
    try:
        with open(out_path, "w", encoding="utf-8") as f:
            f.write(plan.text)
    except OSError as e:
        _fail(f"cannot write {out_path}: {e.strerror or e}")
    verification = None
    if verify_runs:
        from tiltlab.engine.app.plan.verify import verification_lines, verify  # start-up: the simulator and reports

        verification = verify(plan, out_path, verify_runs)
    if fmt == "json":
        out = plan_json(plan)
        if verification is not None:
            out["verify"] = _verification_json(verification)
        print(jsonout.dumps(out, indent=2, ensure_ascii=False))
        return
    n = sum(r.repeats for g in plan.groups for r in g.rungs)
    print(f"wrote {out_path}: {n} measurements, {plan.design}, station time {plan.station_time_s:.0f} s at most, "
          f"{plan.expected_station_time_s:.0f} s expected (tiltlab check's estimates)")
    for a in plan.request.axes:
        gp, rungs = plan.axis_rungs(a)
        seq = (f", stop_when_decided {', '.join('-' if r.stop_when_decided is None else f'{r.stop_when_decided:g}' for r in rungs)}"
               if any(r.stop_when_decided is not None for r in rungs) else "")
        print(f"  {a}: rungs {', '.join(f'{abs(r.increments_g[a]) * 1e6:.4g}' for r in rungs)} µg, dwells "
              f"{', '.join(f'{r.dwell_s}' for r in rungs)} s, repeats {', '.join(str(r.repeats) for r in rungs)}{seq}; "
              f"p_bracket {plan.p_bracket(a):.4f}, p_tight {plan.p_tight(a):.4f}")
    for w in plan.warnings:
        print(f"  check: {w.render(None)}")
    print()
    for a in plan.request.axes:
        print("\n".join(oc_table(plan, a)))
    if verification is not None:
        print()
        print("\n".join(verification_lines(verification)))


def _verification_json(v) -> dict:
    n = v.runs - len(v.failures)
    return {"runs": n, "true_g": v.true_g, "failures": [{"seed": s, "why": w} for s, w in v.failures],
            "axes": {a: {"p_bracket": c.predicted_bracket, "bracketed": c.bracketed, "small_resolved": c.small_resolved,
                         "rungs": [{"expected_g": r.expected_g, "p_resolved": r.predicted_resolved,
                                    "resolved": r.resolved, "p_failed": r.predicted_failed, "failed": r.failed}
                                   for r in c.rungs]}
                     for a, c in v.axes.items()}}


if __name__ == "__main__":  # pragma: no cover
    command(sys.argv[1:])
