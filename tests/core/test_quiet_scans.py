"""In virtual time the scan loop skips the scans on which nothing could happen (runtime.Executor._skipper):
the run must record exactly what it records with every scan run, and the simulators' promises
(`horizon()`) that the skip rests on must hold.

The comparison runs each procedure twice on the simulated station, once with `Executor.coalesce`
off (every scan latched, checked and tested, the general loop) and once on, and asks for the same run
folder byte for byte (the journal but for its wall-clock stamps) and the same result.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from runtime_helpers import (
    PAPER_STATION,
    run,
    sim_drivers,
    station_variant,
    wall_clock_reads,
    write_procedure,
)

from tiltlab.drivers.sim.imu import SimImu
from tiltlab.drivers.sim.table import SimTurntable
from tiltlab.engine.core.run import executor as runtime
from tiltlab.engine.model.station import load_station

DEG = math.pi / 180.0


def folder(run_dir):
    """Every file of a run folder as bytes; the journal without its wall-clock stamps and the
    folder's own path (a resumed segment names it)."""
    out = {}
    for f in sorted(p for p in run_dir.rglob("*") if p.is_file()):
        data = f.read_bytes()
        if f.name == "journal.jsonl":
            text = data.decode().replace(json.dumps(str(run_dir))[1:-1], "RUN_DIR")
            lines = [json.loads(x) for x in text.splitlines()]
            for e in lines:
                e.pop("wall", None)
            data = lines
        out[str(f.relative_to(run_dir))] = data
    return out


def result_of(r):
    return (r.status, r.reason, r.source, r.samples, r.last_completed_step, r.measurements, r.checks,
            r.station_time_s, r.scans, r.step_results, r.stopped_in_step, r.safe_state_ok)


def both(proc, tmp_path, monkeypatch, observer=lambda: None, **kw):
    """Run `proc` scan by scan and with quiet scans skipped: (result, folder, imu reads, the station
    times at which samples were flushed to the run folder) of each."""
    reads, flushes = [0], []
    read, flush = SimImu.read, runtime.Executor._flush_samples

    def counted(self):
        reads[0] += 1
        return read(self)

    def noted(self):
        flushes.append(self.img.t)
        return flush(self)

    monkeypatch.setattr(SimImu, "read", counted)  # the class's own read: its promise still holds
    monkeypatch.setattr(runtime.Executor, "_flush_samples", noted)
    out = []
    for coalesce in (False, True):
        monkeypatch.setattr(runtime.Executor, "coalesce", coalesce)
        reads[0] = 0
        flushes.clear()
        r, *_ = run(proc, tmp_path / f"runs{int(coalesce)}", observer=observer(), **kw)
        out.append((result_of(r), folder(r.run_dir), reads[0], list(flushes)))
    return out


def assert_same(runs):
    """The same result and run folder, and the samples on disk at the same times (a run killed at
    any moment leaves the same record)."""
    (r0, f0, _, fl0), (r1, f1, _, fl1) = runs
    assert fl0 == fl1
    assert r0 == r1
    assert f0.keys() == f1.keys()
    for name in f0:
        assert f0[name] == f1[name], name


EIGHT_STEP = ("  - start imu\n  - move outer to 0 deg\n  - move inner to 0 deg\n  - move middle to 90 deg\n"
              "  - measure: step inner by $step, middle by $step\n    axes: [x, y]\n"
              "  - move middle to 0 deg\n  - measure: step middle by $step\n    axes: [z]\n  - home\n")


def test_the_8step_records_the_same_and_skips_most_scans(tmp_path, monkeypatch):
    proc = write_procedure(tmp_path, EIGHT_STEP, params="{step: 2 arcsec, dwell: 10 s, settle: 5 s}",
                           interlocks='["not table.fault", "imu.alive"]')
    runs = both(proc, tmp_path, monkeypatch)
    assert_same(runs)
    (r0, _, reads0, _), (_, _, reads1, _) = runs
    assert r0[0] == "completed"
    assert reads0 >= r0[8] - 1  # scan by scan: one read a scan
    assert reads1 < reads0 / 10  # skipped: about one a second, plus the moves' flag changes


def test_an_interlock_on_samples_trips_on_the_same_scan(tmp_path, monkeypatch):
    """Each skipped scan's latest sample is tested (peeked from the IMU before the jump)."""
    hot = station_variant(tmp_path, "hot", {"drift: 0.05 degC/h": "drift: 36 degC/h"})
    proc = write_procedure(tmp_path, EIGHT_STEP, station=hot, interlocks='["not table.fault", "imu.temp < 25.1 degC"]')
    runs = both(proc, tmp_path, monkeypatch)
    assert_same(runs)
    (r0, _, reads0, _), (_, _, reads1, _) = runs
    assert r0[0] == "faulted" and r0[2] == "interlock"
    assert reads1 < reads0 / 10


def test_a_wait_until_on_samples_ends_on_the_same_sample(tmp_path, monkeypatch):
    """|imu.y| > 110 ug is 3 σ of the paper station's noise from its reading (-51 ug): met by one sample
    seconds later, on a scan the skip must not jump over."""
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 1 s\n  - wait until abs(imu.y) > 110 ug timeout 60 s\n"
                                     "  - log \"y {imu.y / 1 ug} ug at {clock.t}\"\n  - sample 1 s\n")
    runs = both(proc, tmp_path, monkeypatch)
    assert_same(runs)
    (r0, f0, reads0, _), (_, _, reads1, _) = runs
    assert r0[0] == "completed"
    (log,) = [e for e in f0["journal.jsonl"] if e["event"] == "log"]
    assert log["t"] > 1.2  # the condition held first well after the wait began
    assert reads1 < reads0 / 5


def test_an_interlock_on_the_clock_keeps_every_scan(tmp_path, monkeypatch):
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 3 s\n  - sample 2 s\n",
                           interlocks='["not table.fault", "clock.t < 4.5 s"]')
    runs = both(proc, tmp_path, monkeypatch)
    assert_same(runs)
    (r0, _, reads0, _), (_, _, reads1, _) = runs
    assert r0[0] == "faulted" and r0[2] == "interlock"
    assert reads1 == reads0


class Ticks(runtime.Observer):
    """Notes the scan and time of every tick."""

    tick_seconds = 0.0

    def __init__(self, every):
        self.tick_every, self.seen = every, []

    def tick(self, ex):
        self.seen.append((ex.scans, ex.img.t, ex.img.samples))


@pytest.mark.clock
def test_an_observer_ticks_on_the_same_scans(tmp_path, monkeypatch):
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 3 s\n  - move middle to 10 deg\n  - sample 2 s\n")
    observers = []

    def make():
        observers.append(Ticks(16))
        return observers[-1]

    assert_same(both(proc, tmp_path, monkeypatch, observer=make))
    assert observers[0].seen == observers[1].seen and len(observers[0].seen) > 30


class Gated(Ticks):
    """Asks for a tick every 16 scans but at most once an hour of wall time: the first is due at once,
    no other comes here."""

    tick_seconds = 3600.0


# the wall clock as on a machine booted half a second, a quarter of an hour (the clock that once made the
# first tick wait for the hour to pass) or ten days ago: the first tick is due at once on each
CLOCK_ORIGINS = pytest.mark.parametrize("booted_s", [0.5, 815.0, 10 * 86400.0])


@pytest.mark.clock
@CLOCK_ORIGINS
def test_no_scan_is_run_for_a_tick_that_its_wall_clock_gate_refuses(tmp_path, monkeypatch, booted_s):
    """The terminal's display asks for a tick every 0.1 s of wall time: a virtual-time run need not
    run the scans on which that tick could not come; with the gate open they are run, as before."""
    wall_clock_reads(monkeypatch, booted_s)
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 3 s\n  - move middle to 10 deg\n  - sample 2 s\n")
    observers = []

    def make():
        observers.append(Gated(16))
        return observers[-1]

    gated = both(proc, tmp_path / "gated", monkeypatch, observer=make)
    plain = both(proc, tmp_path / "plain", monkeypatch)
    ticking = both(proc, tmp_path / "ticking", monkeypatch, observer=lambda: Ticks(16))
    assert_same(gated)
    assert observers[0].seen == observers[1].seen and len(observers[0].seen) == 1  # the same one tick
    (_, _, every_scan, _), (_, _, skipped, _) = gated
    assert skipped == plain[1][2] + 1  # the gated observer costs one scan of its own: its one tick's
    assert skipped < ticking[1][2] < every_scan  # an open gate runs every 16th scan, still fewer than all


# Procedures drawn at random from statements whose waits end in each way the skip must foresee: a
# time, a window's last sample, the table's flags (moves, settle, wait until), a timeout, an
# interlock or assert that trips, the IMU stopped and started again.
STATEMENTS = st.one_of(
    st.builds("wait {:g} s".format, st.sampled_from([0, 0.01, 0.005, 0.3, 1.0, 1.234, 2.5])),
    st.builds("settle {:g} s".format, st.sampled_from([0, 0.5, 1.0, 2.0])),
    st.builds("sample {:g} s".format, st.sampled_from([0.01, 0.5, 1.0, 1.5, 3.0])),
    st.builds("move middle by {:g} deg".format, st.sampled_from([0.001, 0.5, -3, 10])),
    st.builds("move inner to {:g} deg at {:g} deg/s".format, st.sampled_from([0, 2, -1]), st.sampled_from([0.5, 5])),
    st.builds("move outer by {:g} deg nowait".format, st.sampled_from([1, -4])),
    st.builds("wait until table.in_position timeout {:g} s".format, st.sampled_from([0.2, 30])),
    st.builds("wait until clock.t > {:g} s timeout 20 s".format, st.sampled_from([1, 4.5, 9])),
    st.builds("wait until abs(table.middle) > {:g} deg timeout {:g} s".format, st.sampled_from([1, 5]),
              st.sampled_from([0.5, 15])),
    st.builds("assert table.middle < {:g} deg".format, st.sampled_from([5, 50])),
    st.builds("expect abs(imu.y) < {:g} g".format, st.sampled_from([0.1, 2])),
    st.builds("wait until abs(imu.y) > {:g} ug timeout {:g} s".format, st.sampled_from([40, 70, 5e5]),
              st.sampled_from([0.5, 4])),
    st.builds("wait until imu.temp >= {:g} degC timeout 10 s".format, st.sampled_from([25.01, 25.02])),
    st.just("stop imu\n  - wait 0.7 s\n  - start imu"),
    st.just('log "middle {table.middle / 1 deg} at {clock.t}"'),
    st.just("measure: step middle by $step\n    axes: [y]\n    dwell: 1 s\n    settle: 0.5 s"),
)
INTERLOCKS = st.sampled_from(['["not table.fault"]', '["not table.fault", "imu.alive"]',
                              '["table.in_position or clock.t < 1000 s"]', '["abs(table.middle) < 12 deg"]',
                              '["clock.t < 7.5 s"]', '["imu.dropped < 1", "abs(imu.z) < 2 g"]',
                              '["imu.temp < 25.03 degC"]', '["abs(imu.x) < 80 ug or abs(table.middle) > 1 deg"]'])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(st.lists(STATEMENTS, min_size=1, max_size=7), INTERLOCKS, st.booleans())
def test_random_procedures_record_the_same_with_quiet_scans_skipped(tmp_path_factory, monkeypatch, stmts,
                                                                     interlocks, warming):
    tmp = tmp_path_factory.mktemp("q")
    # a warming IMU (36 degC/h) moves imu.temp by its 0.01 degC resolution every second
    station = station_variant(tmp, "hot", {"drift: 0.05 degC/h": "drift: 36 degC/h"}) if warming else PAPER_STATION
    steps = "  - start imu\n" + "".join(f"  - {s}\n" for s in stmts)
    proc = write_procedure(tmp, steps, interlocks=interlocks, station=station)
    assert_same(both(proc, tmp, monkeypatch))


def test_a_resumed_segment_records_the_same(tmp_path, monkeypatch):
    """A resumed run's clock is offset (t_offset): the skip works in the image's time."""
    from runtime_helpers import events

    from tiltlab.engine.app.session import resume

    proc = write_procedure(tmp_path, "  - start imu\n  - sample 2 s\n  - move middle by 5 deg\n  - sample 2 s\n")
    folders = []
    for coalesce in (False, True):
        monkeypatch.setattr(runtime.Executor, "coalesce", coalesce)
        first, *_ = run(proc, tmp_path / f"runs{int(coalesce)}")
        # cut after step 2, as a fault would: drop what followed it from the journal, then resume
        path = first.run_dir / "journal.jsonl"
        lines = path.read_text().splitlines(keepends=True)
        ends = [i for i, x in enumerate(lines) if '"event": "step_end"' in x and '"step": 2,' in x]
        path.write_text("".join(lines[:ends[0] + 1]))
        station = load_station(first.run_dir / "station.yaml")
        r = resume(first.run_dir, drivers=sim_drivers(station, 0), reports=False)
        assert r.status == "completed", r.reason
        assert [e["event"] for e in events(first.run_dir)].count("run_start") == 2
        folders.append((result_of(r), folder(first.run_dir)))
    assert folders[0] == folders[1]


class OwnVirtualClock:
    """A virtual clock that is not drivers/clock.py's: the scan loop knows it by what it says
    (engine/core/devices.Clock.virtual), not by its type."""

    virtual = True

    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep_until(self, t):
        self.t = max(self.t, float(t))


def test_any_clock_that_says_it_is_virtual_has_its_quiet_scans_skipped(tmp_path, monkeypatch):
    from tiltlab.engine.app import session

    reads, read = [0], SimImu.read

    def counted(self):
        reads[0] += 1
        return read(self)

    monkeypatch.setattr(SimImu, "read", counted)
    proc_path = write_procedure(tmp_path, "  - start imu\n  - wait 5 s\n  - sample 5 s\n")
    proc, station = session.load(str(proc_path))
    out = []
    for clock in (sim_drivers(station)[2], OwnVirtualClock()):
        reads[0] = 0
        table = SimTurntable(station, clock)
        imu = SimImu(station, table, clock)
        r = session.start(str(proc_path), out=tmp_path / type(clock).__name__, reports=False, proc=proc,
                          station=station, drivers=(table, imu, clock))
        out.append((result_of(r), folder(r.run_dir), reads[0]))
    (r0, f0, reads0), (r1, f1, reads1) = out
    assert r0[0] == "completed" and r0 == r1 and f0 == f1
    assert reads1 == reads0 < r0[8] / 10  # skipped on both (scan by scan: a read a scan)


# -- the promises


def test_no_promise_from_drivers_that_answer_their_own_way(tmp_path):
    station = load_station(PAPER_STATION)

    class OwnStatus(SimTurntable):
        def status(self):
            return super().status()

    class OwnRead(SimImu):
        def read(self):
            return super().read()

    table, imu, clock = sim_drivers(station)
    assert table.horizon() == (math.inf, math.inf) and imu.horizon() is None  # at rest; IMU not started
    imu.start()
    assert imu.horizon() == math.inf
    imu.stall()
    assert imu.horizon() is None
    imu.stall(False)
    imu.stop()
    assert imu.horizon() is None
    assert OwnStatus(station, clock).horizon() is None
    t2 = SimTurntable(station, clock)
    own = OwnRead(station, t2, clock)
    own.start()
    assert own.horizon() is None
    table.close()
    assert table.horizon() is None


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["outer", "middle", "inner"]), st.floats(-30, 30),
                          st.sampled_from([None, 0.01, 1.0, 20.0]), st.floats(0, 8)), min_size=1, max_size=5),
       st.lists(st.floats(0, 1), min_size=1, max_size=40))
def test_the_table_status_keeps_to_its_horizon(moves, fractions):
    """Between commands, status() before t_flags has the flags of now, before t_pos its positions."""
    station = load_station(PAPER_STATION)
    table, _, clock = sim_drivers(station)
    table.enable()
    for frame, deg, rate, after in moves:
        table.move_by(frame, deg * DEG, None if rate is None else rate * DEG)
        clock.advance(after)
        st0 = table.status()
        t_flags, t_pos = table.horizon()
        now = clock.now()
        span = min(t_flags, t_pos if t_pos > now else math.inf, now + 60.0) - now
        for f in sorted(fractions):
            t = now + f * span
            if t >= min(t_flags, now + 60.0):
                break
            clock.sleep_until(t)
            s = table.status()
            assert (s.in_position, s.moving, s.enabled, s.fault) == (st0.in_position, st0.moving, st0.enabled,
                                                                    st0.fault)
            if t < t_pos:
                assert s.positions == st0.positions


def test_the_imu_promise_holds_while_it_runs(tmp_path):
    station = load_station(PAPER_STATION)
    table, imu, clock = sim_drivers(station)
    table.enable()
    imu.start()
    t_last = -math.inf
    for dt in [0.0, 0.001, 0.004, 0.3, 0.01, 1.0, 0.005, 0.5]:
        clock.advance(dt)
        assert imu.horizon() == math.inf and imu.alive()
        b = imu.read()
        assert not b.counters
        if len(b):
            assert b.t[-1] <= clock.now() + 1e-9 and b.t[0] > t_last
            t_last = b.t[-1]
        if dt == 0.3:
            table.move_by("middle", 5 * DEG)  # a command changes the trajectory, not the promise


# -- durability in virtual time


def test_virtual_time_fsyncs_the_run_folder_once_at_its_close_real_time_at_every_step(tmp_path, monkeypatch):
    """Step boundaries and measurements fsync the journal in real time (a power cut loses no
    completed step); a simulated run in virtual time writes the same through to the OS and is
    fsynced when its folder is closed (docs/decisions.md)."""
    import os

    from tiltlab.engine.app.session import start

    calls = []
    fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), fsync(fd)))
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 0.05 s\n  - sample 0.05 s\n  - log \"done\"\n")
    counts = {}
    for realtime in (False, True):
        calls.clear()
        r = start(str(proc), out=tmp_path / f"runs{int(realtime)}", realtime=realtime, reports=False)
        assert r.status == "completed", r.reason
        counts[realtime] = len(calls)
    assert counts[False] == 2  # samples and journal, each once, at the close
    assert counts[True] >= 2 + 2 * 4  # and every step's start and end


def test_peek_is_what_the_reads_at_those_times_deliver():
    station = load_station(PAPER_STATION)
    table, imu, clock = sim_drivers(station)
    table.enable()
    imu.start()
    clock.advance(0.5)
    imu.read()
    table.move_by("middle", 3 * DEG)  # samples ahead are recomputed: peek sees the new trajectory
    nows = [clock.now() + 0.0025 * j for j in range(1, 300, 7)]
    accel, temp, due = imu.peek(nows)
    got = []
    for t in nows:
        clock.sleep_until(t)
        got.append(imu.read())
    assert [sum(len(b) for b in got[:j + 1]) for j in range(len(nows))] == due
    assert np.array_equal(np.concatenate([b.accel for b in got]), accel)
    assert np.array_equal(np.concatenate([b.temp for b in got]), temp)
    imu.stall()
    assert imu.peek([clock.now() + 1.0]) is None
