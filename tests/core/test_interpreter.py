"""engine/core/interpreter.py: one meaning for both back ends. The runtime does not rely on the checker
having run: a value the checker would refuse is refused by the run too, with the same code."""

from __future__ import annotations

import pytest
from runtime_helpers import PAPER_STATION, sim_drivers, write_procedure

from tiltlab.engine.core import interpreter
from tiltlab.engine.core.check import checker
from tiltlab.engine.core.run.executor import Executor
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang import units as u
from tiltlab.engine.model.station import load_station

STATION = load_station(PAPER_STATION)


def unchecked_run(tmp_path, steps: str, params: str = "{step: 2 arcsec, dwell: 1 s, settle: 1 s}"):
    """Run on the simulator without `tiltlab check` first (as a library user could)."""
    proc = dsl.load_procedure(write_procedure(tmp_path, steps, params=params))
    table, imu, clock = sim_drivers(STATION)
    return Executor(proc, STATION, table, imu, clock).run(), table


def checked_codes(tmp_path, steps: str, params: str = "{step: 2 arcsec, dwell: 1 s, settle: 1 s}"):
    proc = dsl.load_procedure(write_procedure(tmp_path, steps, params=params))
    return [d.code for d in checker.check(proc, STATION).errors]


@pytest.mark.parametrize("steps, params, code, text", [
    ("  - if: 3 deg\n    then: [home]\n", "{n: 1}", "E304", "if: expected a condition"),
    ("  - repeat: $n\n    steps: [home]\n", "{n: 2.5}", "E114", "2.5 is not a whole number"),
    ("  - for: a in $n\n    steps: [home]\n", "{n: 1 deg}", "E304", "for: expected a list"),
    ("  - wait 0 s - 5 s\n", "{n: 1}", "E119", "cannot be negative"),
])
def test_a_value_the_checker_refuses_ends_the_run_with_the_same_code(tmp_path, steps, params, code, text):
    assert code in checked_codes(tmp_path, steps, params)
    result, table = unchecked_run(tmp_path, steps, params)
    assert result.status == "aborted" and "t.yaml:" in result.reason and text in result.reason, result.reason
    assert table.commands == 0  # nothing was sent to the table


def test_an_if_on_a_boolean_variable_takes_the_branch_it_says(tmp_path):
    result, table = unchecked_run(tmp_path, "  - set go = true\n  - if: go\n    then: [move middle to 1 deg]\n"
                                            "    else: [move middle to 2 deg]\n")
    assert result.status == "completed"
    assert table.setpoints()["middle"] == pytest.approx(u.parse_quantity("1 deg", u.ANGLE).value)


def test_defaults_live_in_one_place():
    params = {"dwell": u.Quantity(5.0, u.TIME), "step": u.Quantity(1.0, u.ANGLE)}
    assert interpreter.param_default(params, "dwell", u.TIME) == 5.0
    assert interpreter.param_default(params, "step", u.TIME) is None
    assert interpreter.DEFAULT_DWELL_S == 60.0


def test_interlocks_on_the_imu_are_armed_only_while_it_runs():
    proc = dsl.parse_procedure("tiltlab: 1\nprocedure: p\ninterlocks: [\"not table.fault\", \"imu.alive\"]\n"
                               "steps: [home]\n", "p.yaml")
    assert interpreter.armed_interlocks(proc.interlocks, imu_on=False) == [0]
    assert interpreter.armed_interlocks(proc.interlocks, imu_on=True) == [0, 1]
    assert interpreter.uses_imu(proc.interlocks[1]) and not interpreter.uses_imu(proc.interlocks[0])


def test_a_relative_step_is_the_step_written_and_the_pose_follows_it():
    interp = interpreter.Interpreter(dsl.parse_procedure("tiltlab: 1\nprocedure: p\nsteps: [home]\n", "p.yaml"),
                                     None, STATION, pose=(0.1, 0.2, 0.3))
    t = interpreter.Target(1, 1e-5, True, ir.Num(1e-5, u.ANGLE, None))
    plan = interp._plan((t,), None, None, "move")
    assert plan.delta == (0.0, 1e-5, 0.0) and plan.new == (0.1, 0.2 + 1e-5, 0.3)


def test_both_back_ends_have_every_primitive_and_the_calibration_uses_only_the_public_ones():
    """A `calibrate:`'s runtime part (engine/core/run/calibrate_run.py) goes through the back end's
    primitives (interpreter.Backend: `window`, `record`), never through the executor's own members."""
    import ast
    import inspect

    from tiltlab.engine.core.run import calibrate_run

    primitives = [n for n, v in vars(interpreter.Backend).items() if not n.startswith("_") and callable(v)]
    assert {"window", "record", "calibration", "calibration_window"} <= set(primitives)
    for backend in (checker._Checker, Executor):
        assert [n for n in primitives if not callable(getattr(backend, n, None))] == [], backend
    tree = ast.parse(inspect.getsource(calibrate_run))
    assert sorted({a.attr for a in ast.walk(tree) if isinstance(a, ast.Attribute) and a.attr.startswith("_")}) == []
    assert not [n for n in ast.walk(tree) if isinstance(n, ast.Name) and n.id in ("getattr", "setattr")]
