"""A run on a station with several units: one table move serves every unit, each unit's samples in
its own file, and `on_unit_fault` decides what a failing unit stops."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.sim.imu import SimImu
from tiltlab.drivers.sim.table import SimTurntable
from tiltlab.engine.app import session
from tiltlab.engine.app.console_server import LivePage
from tiltlab.engine.cli.main import main
from tiltlab.engine.core.devices import DriverFault, ImuBatch
from tiltlab.engine.core.run.executor import Observer
from tiltlab.engine.lang.parser import parse_procedure
from tiltlab.engine.model.station import load_station
from tiltlab.engine.record import run_folder as rf

ROOT = Path(__file__).resolve().parents[2]
STATION = ROOT / "tests/data/stations/two-units.yaml"

PROCEDURE = """\
tiltlab: 1
procedure: two-units
station: {station}
{extra}params: {{step: 10 arcsec, bound: 24 ug, dwell: 20 s, settle: 5 s}}
steps:
  - start imu
  - move outer to 0 deg, inner to 0 deg
  - move middle to 1.736542107055 rad
  - measure: step middle by $step
    axes: [y]
    approach: true
    design: before-after
  - measure: step middle by $step
    axes: [y]
    approach: true
    design: before-after
  - stop imu
"""


def write(tmp_path, extra=""):
    path = tmp_path / "two.yaml"
    path.write_text(PROCEDURE.format(station=STATION, extra=extra))
    return path


def test_every_unit_is_recorded_in_its_own_file_on_the_same_moves(tmp_path):
    result = session.start(str(write(tmp_path)), out=tmp_path / "runs", seed=2, reports=False)
    assert result.status == "completed", result.reason
    run = Path(result.run_dir)
    left = rf.read_samples(run / "samples.rec")
    right = rf.read_samples(run / "units" / "right" / "samples.rec")
    assert not (run / "units" / "left").exists()  # the first unit's are the folder's own
    # 200 Hz and 100 Hz over the same station time
    assert abs(left["t"].shape[0] - 2 * right["t"].shape[0]) < 10
    assert abs(left["t"][-1] - right["t"][-1]) < 0.02
    events = rf.read_journal(run / "journal.jsonl")
    start = next(e for e in events if e["event"] == "run_start")
    assert start["units"]["right"]["unit"] == "SN-R2" and start["units"]["left"]["imu"]["name"].startswith("sim")
    ms = [e for e in events if e["event"] == "measurement"]
    assert len(ms) == 2
    for m in ms:
        assert m["units"]["left"]["expected_g"]["y"] == pytest.approx(8e-6, rel=1e-3)
        assert m["units"]["right"]["expected_g"]["y"] == pytest.approx(-8e-6, rel=1e-3)
        assert m["expected_g"] == m["units"]["left"]["expected_g"]
    # right's y sees the step reversed, in its own samples: its after window minus its before window
    m = ms[0]
    t, y = right["t"], right["ay"]
    before = y[(t >= m["before"][0]) & (t <= m["before"][1])].mean()
    after = y[(t >= m["after"][0]) & (t <= m["after"][1])].mean()
    assert after - before < -1e-6  # 8 ug reversed, less right's 2.5 ug half dead band


class FailingImu(SimImu):
    """A simulated unit whose driver fails from a station time on (a cable pulled)."""

    fail_at = 70.0  # s: after the first measurement, in the second one's before window

    def read(self):
        if self.clock.now() >= self.fail_at:
            raise DriverFault("sim imu: link lost (test)")
        return super().read()


def unit_drivers(path, left=SimImu, right=SimImu):
    """The procedure at `path`, the station, and simulated drivers of its two units of classes `left`
    and `right` (each its own seed stream) on one simulated table."""
    st = load_station(STATION)
    clock = VirtualClock(0.0)
    table = SimTurntable(st, clock, seed=0)
    first = left(st.view("left"), table, clock, seed=0, unit_stream=0)
    other = right(st.view("right"), table, clock, seed=0, unit_stream=1)
    proc = parse_procedure(path.read_text(), str(path))
    return proc, st, (table, first, clock, {"right": other})


def execute(tmp_path, proc, st, drivers, **kw):
    """The run in a folder of its own, its sources copied as `tiltlab run` copies them: (result, folder)."""
    d = tmp_path / "run"
    d.mkdir()
    rf.copy_sources(d, proc.file, STATION)
    return session.execute(proc, st, d, drivers=drivers, **kw), d


def test_a_failing_unit_stops_the_run_by_default(tmp_path):
    result, d = execute(tmp_path, *unit_drivers(write(tmp_path), right=FailingImu), reports=False)
    assert result.status == "faulted" and "unit right" in result.reason and "link lost" in result.reason
    events = rf.read_journal(d / "journal.jsonl")
    assert any(e["event"] == "safe_state" for e in events)


def test_on_unit_fault_continue_stops_only_that_units_record(tmp_path):
    result, d = execute(tmp_path, *unit_drivers(write(tmp_path, "on_unit_fault: continue\n"), right=FailingImu),
                        reports=False)
    assert result.status == "completed", result.reason
    events = rf.read_journal(d / "journal.jsonl")
    faults = [e for e in events if e["event"] == "unit_fault"]
    assert len(faults) == 1 and faults[0]["unit"] == "right" and faults[0]["serial"] == "SN-R2"
    ms = [e for e in events if e["event"] == "measurement"]
    assert [m["units"]["right"].get("lost", False) for m in ms] == [False, True]
    right = rf.read_samples(d / "units" / "right" / "samples.rec")
    assert right["t"][-1] < FailingImu.fail_at
    left = rf.read_samples(d / "samples.rec")
    assert left["t"][-1] >= ms[-1]["after"][1]  # the first unit recorded to the end
    assert np.all(np.diff(right["t"]) > 0)


def test_a_run_a_unit_stopped_is_resumed_with_every_unit(tmp_path):
    first, d = execute(tmp_path, *unit_drivers(write(tmp_path), right=FailingImu), reports=False)
    assert first.status == "faulted" and first.last_completed_step == 4
    again = session.resume(d, reports=True)  # the station's own drivers: both units simulated afresh
    assert again.status == "completed", again.reason
    right = rf.read_samples(d / "units" / "right" / "samples.rec")
    assert right["t"][-1] > FailingImu.fail_at and np.all(np.diff(right["t"]) > 0)  # appended, in order
    res = json.loads((d / "result.json").read_text())
    for name in ("left", "right"):  # the re-run step 5 counts for each unit, the faulted one not
        assert [m["step"] for m in res["duts"][name]["measurements"]] == [4, 5]


def test_unit_option_is_refused_on_a_station_with_several_units(tmp_path):
    r = CliRunner().invoke(main, ["run", str(write(tmp_path)), "--unit", "SN-X", "--out", str(tmp_path / "runs")])
    assert r.exit_code == 2 and "imus:" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "runs").exists()  # nothing ran


class CountingImu(SimImu):
    """A simulated unit whose driver keeps a counter (as the serial IMU's), one more on every batch."""

    reads = 0

    def read(self):
        b = super().read()
        if b.seq.shape[0]:
            self.reads += 1
        return ImuBatch(b.seq, b.t, b.accel, b.temp, b.gyro, {"batches": self.reads})


def test_the_first_unit_failing_stops_the_run_by_default(tmp_path):
    result, d = execute(tmp_path, *unit_drivers(write(tmp_path), left=FailingImu, right=CountingImu), reports=False)
    assert result.status == "faulted" and "link lost" in result.reason
    events = rf.read_journal(d / "journal.jsonl")
    assert any(e["event"] == "safe_state" for e in events)
    assert not any(e["event"] == "unit_fault" for e in events)


def test_on_unit_fault_continue_goes_on_with_the_next_unit_when_the_first_fails(tmp_path):
    proc, st, drivers = unit_drivers(write(tmp_path, "on_unit_fault: continue\n"), left=FailingImu, right=CountingImu)
    result, d = execute(tmp_path, proc, st, drivers, reports=True)  # (drivers[3]: the other units)
    assert result.status == "completed", result.reason
    events = rf.read_journal(d / "journal.jsonl")
    faults = [e for e in events if e["event"] == "unit_fault"]
    assert len(faults) == 1 and faults[0]["unit"] == "left" and faults[0]["serial"] == "SN-L1"
    assert "link lost" in faults[0]["reason"]
    ms = [e for e in events if e["event"] == "measurement"]
    assert [m["units"]["left"].get("lost", False) for m in ms] == [False, True]
    assert [m["units"]["right"].get("lost", False) for m in ms] == [False, False]
    left = rf.read_samples(d / "samples.rec")
    assert FailingImu.fail_at - 1.0 < left["t"][-1] < FailingImu.fail_at  # what arrived is kept, no more
    right = rf.read_samples(d / "units" / "right" / "samples.rec")
    assert np.all(np.diff(right["t"]) > 0) and right["t"][-1] >= ms[-1]["after"][1]
    t, y = right["t"], right["ay"]
    for m in ms:  # right's windows complete at its 100 Hz, in its own file, both before and after the fault
        for t0, t1 in (m["before"], m["after"]):
            assert abs(((t >= t0) & (t <= t1)).sum() - 100 * (t1 - t0)) <= 2
    # after the fault the engine's windows are right's: its step reversed, as its own file says
    m = ms[1]
    before = y[(t >= m["before"][0]) & (t <= m["before"][1])].mean()
    after = y[(t >= m["after"][0]) & (t <= m["after"][1])].mean()
    assert after - before < -1e-6
    assert m["observed_g"]["y"] < -1e-6
    res = json.loads((d / "result.json").read_text())
    assert [mm["step"] for mm in res["duts"]["right"]["measurements"]] == [4, 5]
    assert res["duts"]["right"]["incomplete_measurements"] == []
    second = res["duts"]["right"]["measurements"][1]  # 8 ug reversed, less right's 2.5 ug half dead band
    assert second["expected_g"]["y"] == pytest.approx(-8e-6, rel=1e-3) and -8e-6 < second["difference_g"]["y"] < -4e-6
    assert [mm["step"] for mm in res["duts"]["left"]["measurements"]] == [4]
    # the run's own record (the top level) is the first unit's: samples.rec, counted as the journal says
    assert res["samples"]["count"] == res["samples"]["journal_count"] == left["t"].shape[0]
    # right's driver counters are not the run's own: the journal's imu_counters are the first unit's only
    assert drivers[3]["right"].reads > 0 and not any(e["event"] == "imu_counters" for e in events)


def test_the_live_page_shows_the_first_unit_lost_and_the_next_one_read_on(tmp_path):
    proc, st, drivers = unit_drivers(write(tmp_path, "on_unit_fault: continue\n"), left=FailingImu, right=CountingImu)
    page = LivePage(proc, st, None)
    page.tick_seconds = 0.0  # a tick every 32 scans whatever the machine's speed
    try:
        result, d = execute(tmp_path, proc, st, drivers, observer=page, reports=False)
    finally:
        page.close()
    assert result.status == "completed", result.reason
    _, data = page.snapshot()
    units = {u["name"]: u for u in data["live"]["units"]}
    assert "link lost" in units["left"]["lost"] and not units["right"]["lost"]
    left = rf.read_samples(d / "samples.rec")
    right = rf.read_samples(d / "units" / "right" / "samples.rec")
    assert units["left"]["samples"] == left["t"].shape[0]  # its count stopped at the fault
    assert units["left"]["y"] == float(left["ay"][-1])
    n = units["right"]["samples"]  # right's went on to the last tick, 32 scans at most before the end
    assert 0 <= right["t"].shape[0] - n <= 40 and units["right"]["y"] == float(right["ay"][n - 1])


class LaterFailingImu(FailingImu):
    fail_at = 80.0  # s: after the first unit's fault, in the second measurement's after window


def test_when_every_unit_has_failed_the_run_stops_in_its_safe_state(tmp_path):
    result, d = execute(tmp_path, *unit_drivers(write(tmp_path, "on_unit_fault: continue\n"), left=FailingImu,
                                                right=LaterFailingImu), reports=False)
    assert result.status == "faulted" and "every unit has failed" in result.reason, result.reason
    assert result.last_completed_step == 4
    events = rf.read_journal(d / "journal.jsonl")
    assert [e["unit"] for e in events if e["event"] == "unit_fault"] == ["left", "right"]
    assert any(e["event"] == "safe_state" for e in events)
    fault = next(e for e in events if e["event"] == "fault")
    assert fault["t"] >= LaterFailingImu.fail_at
    right_rec = rf.read_samples(d / "units" / "right" / "samples.rec")
    assert FailingImu.fail_at < right_rec["t"][-1] < LaterFailingImu.fail_at  # what it sent is kept


class StallAt(Observer):
    """Stalls a simulated unit (it stops sending, its link up) at the first tick at or after a station
    time: every 32 scans, whatever the machine's speed."""

    tick_seconds = 0.0

    def __init__(self, imu, at_s):
        self.imu, self.at_s, self.stalled_at = imu, at_s, None

    def tick(self, ex_):
        if self.stalled_at is None and ex_.img.t >= self.at_s:
            self.imu.stall()
            self.stalled_at = ex_.img.t


def test_the_first_unit_falling_silent_under_continue_hands_on_to_the_next(tmp_path):
    # plain simulated units: the first stops sending, its link up (the executor's watch for silence)
    proc, st, drivers = unit_drivers(write(tmp_path, "on_unit_fault: continue\n"))
    stall = StallAt(drivers[1], 70.0)
    result, d = execute(tmp_path, proc, st, drivers, observer=stall, reports=True)
    assert result.status == "completed", result.reason
    events = rf.read_journal(d / "journal.jsonl")
    faults = [e for e in events if e["event"] == "unit_fault"]
    assert [f["unit"] for f in faults] == ["left"] and stall.stalled_at < faults[0]["t"] < stall.stalled_at + 3
    assert rf.read_samples(d / "samples.rec")["t"][-1] <= stall.stalled_at
    res = json.loads((d / "result.json").read_text())
    right_ms = res["duts"]["right"]["measurements"]
    assert [m["step"] for m in right_ms] == [4, 5] and res["duts"]["right"]["incomplete_measurements"] == []
    assert -8e-6 < right_ms[1]["difference_g"]["y"] < -4e-6
