"""engine/core/run/scan_timing.py: a real-time scan's wake-up lateness (the scheduler's) apart from its work
(the drivers' round trips), on clocks that say exactly when each sleep ends (no timed assertions)."""

import math

import pytest
from runtime_helpers import write_procedure

from tiltlab.drivers.clock import VirtualClock
from tiltlab.engine.core.run.scan_timing import Histogram, ScanTiming, summary_text


class LateClock(VirtualClock):
    """A virtual clock whose sleeps end late by the next of `lateness` (s), as a loaded machine's do."""

    def __init__(self, lateness, t0=0.0):
        super().__init__(t0)
        self.lateness = iter(lateness)
        self.sleeps = []

    def sleep_until(self, t):
        self.sleeps.append(t)
        super().sleep_until(t)
        self.advance(next(self.lateness, 0.0))


def test_lateness_is_the_wake_time_minus_the_scheduled_time_and_the_work_is_apart():
    late = [0.0002, 0.0005, 0.0001, 0.0030]
    work = [0.0040, 0.0010, 0.0025, 0.0060]
    clock = LateClock(late)
    timing = ScanTiming(clock)
    t_next = 0.0
    for w in work:
        clock.advance(w)  # the scan's work: latch, logic, outputs
        t_next += 0.010
        timing.sleep_until(t_next)
    assert timing.late.n == 4 and timing.behind == 0
    # nearest rank: p50 of four is the 2nd smallest; the bins are 1 µs wide (upper edge reported)
    assert timing.late.quantile(0.5) == pytest.approx(0.0002, abs=1.1e-6)
    assert timing.late.max == pytest.approx(0.0030)
    # the first sleep has no wake-up before it: three works, three periods
    assert timing.work.n == 3 and timing.work.max == pytest.approx(0.0060)
    assert timing.work.quantile(0.5) == pytest.approx(0.0025, abs=1.1e-6)
    # a period is the scheduled 10 ms plus the difference of two wake-ups' lateness
    assert timing.period.max == pytest.approx(0.010 + 0.0030 - 0.0001)
    s = timing.summary(overruns=0)
    assert s["wake_late_ms"] == {"p50": pytest.approx(0.2, abs=0.0011), "p99": 3.0, "max": 3.0}
    assert s["wakeups"] == 4 and s["behind"] == 0 and s["overruns"] == 0
    assert "wake-up late p50 0.20" in summary_text(s)


def test_a_grid_point_already_passed_is_not_counted_as_the_schedulers_lateness():
    clock = LateClock([])
    timing = ScanTiming(clock)
    clock.advance(0.015)  # the work overran the 10 ms grid point: the loop does not sleep
    timing.sleep_until(0.010)
    assert clock.sleeps == [] and timing.behind == 1 and timing.late.n == 0


def test_histogram_quantiles_by_nearest_rank_on_fine_and_coarse_bins():
    h = Histogram()
    assert math.isnan(h.quantile(0.5)) and h.summary_ms() is None
    for us in range(1, 101):  # 1 … 100 µs
        h.add(us * 1e-6 - 1e-9)
    assert h.quantile(0.5) == pytest.approx(50e-6) and h.quantile(0.99) == pytest.approx(99e-6)
    h.add(0.2345)  # beyond 50 ms: 100 µs bins, and the maximum stays exact
    assert h.quantile(1.0) == pytest.approx(0.2345) and h.max == 0.2345
    h.add(5.0)  # beyond 1 s: the last bin
    assert h.quantile(1.0) == 5.0 and h.n == 102


@pytest.mark.clock
def test_the_runtime_times_every_real_time_scan_from_its_scheduled_grid_point(tmp_path):
    """The executor in real time on a clock whose every sleep ends 0.3 ms late: run_end's scan_timing
    says 0.3 ms for every wake-up, and the loop slept on every scan (none behind)."""
    from tiltlab.drivers.sim.imu import SimImu
    from tiltlab.drivers.sim.table import SimTurntable
    from tiltlab.engine.app.session import load
    from tiltlab.engine.core.run.executor import Executor
    from tiltlab.engine.record.run_folder import Journal, read_journal

    proc_path = write_procedure(tmp_path, "  - start imu\n  - wait 0.5 s\n")
    proc, station = load(str(proc_path), None)
    clock = LateClock(iter(lambda: 0.0003, None))
    table = SimTurntable(station, clock)  # the simulators read the same (late) time
    imu = SimImu(station, table, clock)
    journal = Journal(tmp_path / "journal.jsonl")
    result = Executor(proc, station, table, imu, clock, journal=journal, realtime=True).run()
    journal.close()
    assert result.status == "completed", result.reason
    end = [e for e in read_journal(tmp_path / "journal.jsonl") if e["event"] == "run_end"][0]
    st = end["scan_timing"]
    assert st == result.scan_timing
    assert st["wakeups"] == result.scans > 40 and st["behind"] == 0
    assert st["wake_late_ms"]["p50"] == st["wake_late_ms"]["max"] == pytest.approx(0.3, abs=0.0011)
    # each sleep was asked for a grid point of the 10 ms scan (t_first + k * period)
    t0 = clock.sleeps[0] - station.scan_period
    k = [(t - t0) / station.scan_period for t in clock.sleeps]
    assert all(abs(x - round(x)) < 1e-6 for x in k)


def test_a_virtual_time_run_has_no_scan_timing(tmp_path):
    from runtime_helpers import run

    result, *_ = run(write_procedure(tmp_path, "  - wait 1 s\n"), tmp_path / "runs")
    assert result.scan_timing is None
