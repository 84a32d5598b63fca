"""A measured rate segment, `rotate FRAME at RATE for T as NAME`: a window over whole revolutions at
the rate, known to the dry run, journalled by the run (docs/dsl.md, "Rate mode")."""

import math
from pathlib import Path

import numpy as np
import pytest
from runtime_helpers import events, samples

from tiltlab.engine.app import session
from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model.station import load_station

ROOT = Path(__file__).resolve().parents[2]
RATE_TABLE = ROOT / "procedures/stations/rate-table.yaml"
PAPER = ROOT / "procedures/stations/paper.yaml"


def check(steps, station_path=RATE_TABLE):
    text = "tiltlab: 1\nprocedure: t\nsteps:\n  - start imu\n" + steps + "  - stop imu\n"
    return checker.check(dsl.parse_procedure(text, "t.yaml"), load_station(station_path))


def errors(result):
    return [(d.code, d.line) for d in result.diagnostics if d.severity == "error"]


def test_the_name_is_parsed_after_the_time():
    proc = dsl.parse_procedure("tiltlab: 1\nprocedure: t\nsteps:\n  - rotate outer at -90 deg/s for 10 s as spin\n", "t.yaml")
    assert proc.steps[0].stmt.name == "spin" and proc.steps[0].stmt.duration is not None


def test_the_dry_run_knows_the_whole_revolutions_and_the_window():
    r = check("  - rotate outer at 90 deg/s for 10 s as spin\n")
    assert errors(r) == []
    # 10 s at 90 deg/s less the guard of two scans (20 ms): 2.49 turns, so 2 whole ones in 8 s
    assert r.rate_windows == [{"step": 2, "line": 5, "name": "spin", "frame": "outer", "rate_dps": 90.0,
                               "revolutions": 2, "window_s": pytest.approx(8.0)}]
    plain = check("  - rotate outer at 90 deg/s for 10 s\n")
    assert r.duration_s == pytest.approx(plain.duration_s, abs=0.05)  # the same station time
    assert r.to_json()["rate_windows"][0]["revolutions"] == 2


def test_less_than_a_revolution_is_e419_and_a_unit_without_gyro_e418():
    assert errors(check("  - rotate outer at 10 deg/s for 30 s as slow\n")) == [("E419", 5)]
    assert errors(check("  - rotate outer at 10 deg/s for 40 s as spin\n", PAPER)) == [("E418", 5)]


def test_a_measured_segment_needs_the_imu():
    text = "tiltlab: 1\nprocedure: t\nsteps:\n  - rotate outer at 90 deg/s for 10 s as spin\n"
    r = checker.check(dsl.parse_procedure(text, "t.yaml"), load_station(RATE_TABLE))
    assert errors(r) == [("E413", 4)]


def test_the_run_journals_a_window_of_whole_revolutions_at_the_rate(tmp_path):
    proc = tmp_path / "spin.yaml"
    proc.write_text(f"tiltlab: 1\nprocedure: spin\nstation: {RATE_TABLE}\nsteps:\n  - start imu\n"
                    "  - rotate outer at -90 deg/s for 10 s as spin\n  - stop imu\n")
    result = session.start(str(proc), out=tmp_path / "runs", seed=2, reports=False)
    run = Path(result.run_dir)
    (w,) = [e for e in events(run, "window") if e["phase"] == "spin"]
    assert w["t1"] - w["t0"] == pytest.approx(8.0, abs=0.006)
    s = samples(run)
    inside = (s["t"] >= w["t0"]) & (s["t"] <= w["t1"])
    assert w["n"] == int(inside.sum())
    # the table's rate all along the window: the outer frame at -90 deg/s, seen by the z gyro
    assert np.abs(s["gz"][inside] + 90.0).max() < 0.05
    assert result.status == "completed" and math.isfinite(w["t0"])
