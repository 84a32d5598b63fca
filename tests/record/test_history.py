"""The run history: every run indexed at its start and its end, listed and filtered by `tiltlab runs`,
a unit's figures by `tiltlab history`, the index rebuilt from the run folders; on SQLite and on a
real PostgreSQL server (tests/pg_server.py), including two stations writing to it at once."""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import subprocess
import threading
import time
from pathlib import Path

import pytest
from pg_server import pg_server, pg_url  # noqa: F401  (fixtures)
from runtime_helpers import PAPER_STATION, TILTLAB, station_variant, write_procedure

from tiltlab.engine.app import session
from tiltlab.engine.record import history as hist

# one measurement whose step the 10-ug simulated triad resolves: a bracket for y
STEPS = ("  - start imu\n"
         "  - move middle to 45 deg\n"
         "  - measure: step middle by $step\n    axes: [y]\n    dwell: 2 s\n"
         "  - home\n")
PARAMS = "{step: 20 arcsec, dwell: 2 s, settle: 1 s, bound: 100 ug}"


@pytest.fixture(autouse=True)
def _no_figures(monkeypatch):  # the run reports' figures are not what these tests look at
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    monkeypatch.delenv(hist.ENV, raising=False)


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path):
    if request.param == "sqlite":
        return str(tmp_path / "index" / hist.SQLITE_NAME)
    return request.getfixturevalue("pg_url")


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k != hist.ENV}
    env.update(PYTHONUNBUFFERED="1", TILTLAB_REPORT_PLOTS="0", **extra)
    return env


def cli(args, cwd, timeout=120, **env):
    return subprocess.run(TILTLAB + args, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=_env(**env))


def _run(tmp_path, db_url, *, name="h", unit=None, station=PAPER_STATION, out=None, seed=0):
    """`tiltlab run` in-process as the CLI does it: the indexer as an observer, then `finish`."""
    proc = write_procedure(tmp_path, STEPS, name=name, params=PARAMS, station=station)
    idx = hist.Indexer(db_url)
    res = session.start(str(proc), out=out or tmp_path / "runs", observer=idx, unit=unit, seed=seed)
    idx.finish(res.run_dir)
    assert idx.close(30) and not idx.failed  # its rows are written by a thread of its own: all of them
    return res


def test_a_run_is_indexed_when_it_starts_and_again_when_it_ends(tmp_path, db_url):
    seen = []

    class Probe(hist.Indexer):
        def step_start(self, step):  # while the run goes, the index already has it, as running
            assert self.wait(30)  # the writer thread has written what was queued
            with hist.History(db_url) as h:
                seen.append([(r.status, r.unit) for r in h.runs()])

    proc = write_procedure(tmp_path, STEPS, name="h", params=PARAMS)
    idx = Probe(db_url)
    res = session.start(str(proc), out=tmp_path / "runs", observer=idx, unit="SN-7")
    assert seen and seen[0] == [("running", "SN-7")]
    idx.finish(res.run_dir)
    assert idx.close(30)
    with hist.History(db_url) as h:
        (rec,) = h.runs()
    assert rec.status == "completed" and rec.unit == "SN-7" and rec.procedure == "h" and rec.station == "paper"
    assert rec.run_dir == str(Path(res.run_dir).resolve())
    result = json.loads((Path(res.run_dir) / "result.json").read_text())
    assert rec.procedure_sha256 == result["header"]["procedure_sha256"]
    assert rec.started_at == result["header"]["start_wall"] and rec.ended_at == result["header"]["end_wall"]
    (y,) = rec.axes
    assert (y.axis, y.lower_g, y.upper_g) == ("y", result["resolution"]["y"]["lower_g"], result["resolution"]["y"]["upper_g"])
    assert y.upper_g is not None  # the step is resolved: a real bracket, not an empty one


def test_the_index_is_rebuilt_from_the_run_folders_with_the_same_rows(tmp_path, db_url):
    a = _run(tmp_path, db_url, name="a", unit="SN-1")
    b = _run(tmp_path, db_url, name="b", unit="SN-2")
    with hist.History(db_url) as h:
        before = [r.as_json() for r in h.runs()]
    fresh = str(tmp_path / "fresh.sqlite")
    with hist.History(fresh) as h:
        assert {Path(r.run_dir).name for r in h.rebuild(tmp_path / "runs")} == {Path(a.run_dir).name, Path(b.run_dir).name}
        after = [r.as_json() for r in h.runs()]
    volatile = ("indexed_at",)
    assert [{k: v for k, v in r.items() if k not in volatile} for r in before] == \
           [{k: v for k, v in r.items() if k not in volatile} for r in after]
    with hist.History(db_url) as h:  # rebuilding into the same index adds nothing
        h.rebuild(tmp_path / "runs")
        assert len(h.runs()) == 2


def test_runs_lists_and_filters_by_procedure_unit_station_status_and_date(tmp_path, db_url):
    other = station_variant(tmp_path, "bench2", {"station: paper": "station: bench-2"})
    _run(tmp_path, db_url, name="alpha", unit="SN-1")
    _run(tmp_path, db_url, name="beta", unit="SN-2", station=other)
    with hist.History(db_url) as h:  # an aborted run, as an interrupted one is indexed
        rec = h.runs(procedure="beta")[0]
        rec.run_key, rec.status, rec.procedure, rec.started_at = "k-aborted", "aborted", "gamma", "2020-01-02T03:04:05.000Z"
        h.upsert(rec)

    from click.testing import CliRunner

    from tiltlab.engine.cli.history import runs_command

    def listed(*args):  # in-process, as the command line gives it (fast: no interpreter start-up)
        r = CliRunner().invoke(runs_command, ["--db", db_url, "--format", "json", *args])
        assert r.exit_code == 0, r.output
        return sorted(x["procedure"] for x in json.loads(r.output))

    assert listed() == ["alpha", "beta", "gamma"]
    assert listed("--procedure", "alpha") == ["alpha"]
    assert listed("--unit", "SN-2") == ["beta", "gamma"]
    assert listed("--station", "bench-2") == ["beta", "gamma"]
    assert listed("--status", "aborted") == ["gamma"]
    assert listed("--until", "2020-01-02") == ["gamma"]  # a date covers its whole day
    assert listed("--since", "2020-01-03") == ["alpha", "beta"]
    assert listed("--limit", "1") == ["beta"]  # the most recent
    table = cli(["runs", "--db", db_url], tmp_path)
    assert table.returncode == 0 and "3 run(s)" in table.stdout and "y (" in table.stdout
    bad = cli(["runs", "--db", db_url, "--since", "2020-13-01"], tmp_path)
    assert bad.returncode == 2 and "is not a date" in bad.stderr and "Traceback" not in bad.stderr


def test_history_shows_a_units_figures_and_writes_a_report_with_the_trend_plot(tmp_path, db_url):
    for seed in (1, 2):
        _run(tmp_path, db_url, name="stair", unit="SN-9", seed=seed)
    _run(tmp_path, db_url, name="stair", unit="SN-other")
    with hist.History(db_url) as h:  # a calibration in result.json is indexed with its numbers
        rec = h.runs(unit="SN-9")[-1]
        rec.calibration = {"bias_g": {"x": 3.5e-5, "y": -2.2e-5}, "fit": "ok"}
        h.upsert(rec)
    report = tmp_path / "hist.html"
    r = cli(["history", "--unit", "SN-9", "--db", db_url, "--report", str(report)], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "unit SN-9: 2 run(s)" in r.stdout and "SN-other" not in r.stdout
    assert "bias_g.x 3.5e-05" in r.stdout
    html = report.read_text()
    assert 'id="plot-resolution-trend"' in html and "data:image/png;base64," in html
    assert 'id="plot-calibration-trend"' in html and "<script" not in html
    assert html.count("<tr><td>") == 2
    none = cli(["history", "--unit", "nobody", "--db", db_url], tmp_path)
    assert none.returncode == 1 and "no runs of unit nobody" in none.stdout


def test_the_unit_comes_from_the_station_unless_given(tmp_path):
    db = str(tmp_path / "i.sqlite")
    st = station_variant(tmp_path, "withunit", {"station: paper": "station: paper\nunit: IMU-0042"})
    _run(tmp_path, db, name="s1", station=st)
    _run(tmp_path, db, name="s2", station=st, unit="IMU-9999")
    with hist.History(db) as h:
        assert [(r.procedure, r.unit) for r in h.runs()] == [("s1", "IMU-0042"), ("s2", "IMU-9999")]


def test_tiltlab_run_indexes_into_the_runs_folder_by_default_and_says_when_it_cannot(tmp_path):
    proc = write_procedure(tmp_path, STEPS, name="cli", params=PARAMS)
    r = cli(["run", str(proc), "--out", "runs", "--unit", "SN-5", "--operator", "ada"], tmp_path)
    assert r.returncode == 0, r.stderr
    with hist.History(str(tmp_path / "runs" / hist.SQLITE_NAME)) as h:
        (rec,) = h.runs()
    assert (rec.unit, rec.operator, rec.status) == ("SN-5", "ada", "completed")
    listed = cli(["runs"], tmp_path)  # `tiltlab runs` reads ./runs by default
    assert "SN-5" in listed.stdout and "completed" in listed.stdout
    # an unreachable database costs a warning, never the run
    r = cli(["run", str(proc), "--out", "runs2"], tmp_path, TILTLAB_DB="postgresql://postgres@127.0.0.1:1/none")
    assert r.returncode == 0 and "run history postgresql://postgres@127.0.0.1:1/none not updated" in r.stderr
    assert "tiltlab runs --rebuild" in r.stderr and "Traceback" not in r.stderr


def test_tiltlab_run_writes_the_final_row_once_with_result_json_before_report_html(tmp_path, monkeypatch):
    """The row is final as soon as result.json is on disk: `tiltlab run` writes it while the figures
    are drawn, and its second call at the end writes nothing again."""
    from click.testing import CliRunner

    from tiltlab.engine.cli.main import main

    writes = []
    real_write = hist.Indexer._write

    def spy(self, rec, final):
        if final:
            folder = Path(rec.run_dir)
            writes.append(sorted(p.name for p in folder.glob("re*")))
        return real_write(self, rec, final)

    monkeypatch.setattr(hist.Indexer, "_write", spy)
    proc = write_procedure(tmp_path, STEPS, name="cli", params=PARAMS)
    r = CliRunner().invoke(main, ["run", str(proc), "--out", str(tmp_path / "runs")])
    assert r.exit_code == 0, r.output
    assert writes == [["report.md", "result.json"]]  # once, and report.html not written yet
    with hist.History(str(tmp_path / "runs" / hist.SQLITE_NAME)) as h:
        (rec,) = h.runs()
    assert rec.status == "completed" and [a.axis for a in rec.axes] == ["y"]


def test_an_indexer_writes_a_folders_final_row_once(tmp_path, db_url):
    res = _run(tmp_path, db_url, name="once")
    idx = hist.Indexer(db_url)
    calls = []
    idx._write = lambda rec, final: calls.append(final)
    idx.finish(res.run_dir)
    idx.finish(res.run_dir)
    assert calls == [True]


def test_a_database_at_schema_1_is_migrated_keeping_its_rows(tmp_path):
    path = tmp_path / "old.sqlite"
    c = sqlite3.connect(path)
    c.execute("CREATE TABLE schema_version (version INTEGER NOT NULL, applied_at TEXT NOT NULL)")
    for stmt in hist.MIGRATIONS[0][1]:
        c.execute(stmt)
    c.execute("INSERT INTO schema_version VALUES (1, 'then')")
    c.execute("INSERT INTO runs (run_key, run_dir, status, started_at, indexed_at) VALUES ('k', '/r', 'completed', '2025', 'then')")
    c.commit()
    c.close()
    with hist.History(str(path)) as h:
        assert h.version() == hist.SCHEMA_VERSION == 2
        (rec,) = h.runs()
        assert rec.run_key == "k" and rec.calibration is None and rec.axes == []
    c = sqlite3.connect(path)
    c.execute("UPDATE schema_version SET version = 99 WHERE version = 2")
    c.commit()
    c.close()
    with pytest.raises(hist.HistoryError, match="schema version 99"):
        hist.History(str(path))


def test_postgresql_schema_has_its_version_and_concurrent_writers_neither_lose_nor_duplicate(pg_url):
    with hist.History(pg_url) as h:
        assert h.version() == hist.SCHEMA_VERSION
    errors = []

    def station(n):
        try:
            with hist.History(pg_url) as h:  # each "station" migrates (a no-op) and writes its runs
                for i in range(20):
                    rec = hist.RunRecord(run_key=f"s{n}-{i}", run_dir=f"/st{n}/{i}", station=f"st{n}", status="running",
                                         started_at=f"2026-01-01T00:00:{i:02d}.000Z", indexed_at="x")
                    h.upsert(rec, final=False)
                    rec.status = "completed"
                    rec.axes = [hist.AxisFigure("z", 1e-6, 2e-6)]
                    h.upsert(rec)
                    shared = hist.RunRecord(run_key="shared", run_dir="/shared", status="completed", indexed_at="x")
                    h.upsert(shared)
        except Exception as e:  # pragma: no cover - the assertion below shows it
            errors.append(e)

    threads = [threading.Thread(target=station, args=(n,)) for n in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    with hist.History(pg_url) as h:
        runs = h.runs()
    keys = [r.run_key for r in runs]
    assert len(keys) == len(set(keys)) == 4 * 20 + 1
    assert all(r.axes == [hist.AxisFigure("z", 1e-6, 2e-6)] for r in runs if r.run_key != "shared")


def test_two_simulated_stations_write_one_postgresql_at_once_and_each_run_is_listed_once(tmp_path, pg_url):
    procs = []
    for n in (1, 2):
        st = station_variant(tmp_path, f"station{n}", {"station: paper": f"station: lab-{n}"})
        proc = write_procedure(tmp_path, STEPS, name=f"p{n}", params=PARAMS, station=st)
        procs.append(subprocess.Popen(TILTLAB + ["run", str(proc), "--out", f"runs{n}", "--unit", f"SN-{n}", "--pace", "20"],
                                      cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      env=_env(TILTLAB_DB=pg_url)))
    for p in procs:
        out, err = p.communicate(timeout=180)
        assert p.returncode == 0, err
        assert "not updated" not in err
    r = cli(["runs", "--format", "json"], tmp_path, TILTLAB_DB=pg_url)
    assert r.returncode == 0, r.stderr
    runs = json.loads(r.stdout)
    assert sorted((x["station"], x["unit"], x["status"]) for x in runs) == [
        ("lab-1", "SN-1", "completed"), ("lab-2", "SN-2", "completed")]
    # the two runs overlapped in time: both were indexed while the other was going
    (a, b) = sorted(runs, key=lambda x: x["started_at"])
    assert b["started_at"] < a["ended_at"]
    assert not (tmp_path / "runs1" / hist.SQLITE_NAME).exists()  # nothing went to a local SQLite file


def test_resume_of_a_run_killed_after_its_run_end_indexes_it_as_what_it_ended(tmp_path, db_url):
    """A run killed between its journal's `run_end` and its final row (here: stopped where the runtime
    says "run ended, reports not yet written") was left `running` in the index; `tiltlab resume`
    finds it completed, writes its reports again and indexes it, and so does a resume that has
    nothing to write again."""
    proc = write_procedure(tmp_path, STEPS, name="killed", params=PARAMS)
    idx = hist.Indexer(db_url)  # the start row, as `tiltlab run` writes it; the kill prevents `finish`
    res = session.start(str(proc), out=tmp_path / "runs", observer=idx, reports=False)
    assert idx.close(30)
    assert res.status == "completed" and not (Path(res.run_dir) / "result.json").exists()
    with hist.History(db_url) as h:
        assert [r.status for r in h.runs()] == ["running"]

    def listed():
        r = cli(["runs", "--format", "json"], tmp_path, TILTLAB_DB=db_url)
        assert r.returncode == 0, r.stderr
        return [(x["status"], [a["axis"] for a in x["axes"]]) for x in json.loads(r.stdout)]

    r = cli(["resume", str(res.run_dir)], tmp_path, TILTLAB_DB=db_url)
    assert r.returncode == 0 and "wrote its missing or stale reports again" in r.stdout, r.stdout + r.stderr
    assert listed() == [("completed", ["y"])]
    with hist.History(db_url) as h:  # the reports are up to date: "nothing to resume" indexes too
        rec = h.runs()[0]
        rec.status = "running"
        h.upsert(rec, final=False)
    r = cli(["resume", str(res.run_dir)], tmp_path, TILTLAB_DB=db_url)
    assert r.returncode == 0 and "nothing to resume" in r.stdout and "wrote" not in r.stdout, r.stdout + r.stderr
    assert listed() == [("completed", ["y"])]


def test_a_refused_resume_of_a_killed_run_indexes_it_as_incomplete(tmp_path, db_url):
    """A run killed in its scan leaves its start row `running`; a resume that is refused (here: the
    folder's procedure copy was edited, E505) still indexes what it found: a run no process holds,
    with no `run_end`."""
    proc = write_procedure(tmp_path, STEPS, name="cut", params=PARAMS)
    idx = hist.Indexer(db_url)
    res = session.start(str(proc), out=tmp_path / "runs", observer=idx, reports=False)
    assert idx.close(30)
    journal = Path(res.run_dir) / "journal.jsonl"
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(l for l in lines if '"run_end"' not in l))  # what a SIGKILL mid-scan leaves
    copy = Path(res.run_dir) / "procedure.yaml"
    copy.write_text(copy.read_text() + "# edited\n")
    r = cli(["resume", str(res.run_dir)], tmp_path, TILTLAB_DB=db_url)
    assert r.returncode == 1 and "E505" in r.stderr + r.stdout, r.stdout + r.stderr
    with hist.History(db_url) as h:
        assert [(x.status, x.reason) for x in h.runs()] == [("incomplete", "the journal has no run_end: the run was killed")]


class BlackHole:
    """A TCP listener on 127.0.0.1 that accepts every connection and never answers: a database host
    whose server has hung (or a firewall that lets the handshake through). The test's own thread
    accepts; the connections are held open, never read nor written, until the end."""

    def __init__(self):
        self.sock = socket.create_server(("127.0.0.1", 0), backlog=16)
        self.port = self.sock.getsockname()[1]
        self.accepted: list[socket.socket] = []
        self.thread = threading.Thread(target=self._accept, daemon=True)
        self.thread.start()

    def _accept(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:  # closed: the test is over
                return
            self.accepted.append(conn)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.sock.close()
        for c in self.accepted:
            c.close()
        self.thread.join(5)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_a_database_that_never_answers_delays_tiltlab_run_by_less_than_a_second(tmp_path, db_url):
    """The index's writes leave the run's path: a database that accepts the connection and never
    answers costs the run at most a second (it cost two connection timeouts, 20 s), a warning, and a
    row that `tiltlab runs --rebuild` writes later into a database that works."""
    proc = write_procedure(tmp_path, STEPS, name="hole", params=PARAMS)

    def timed(out, db):
        t0 = time.monotonic()
        r = cli(["run", str(proc), "--out", out], tmp_path, TILTLAB_DB=db)
        wall_s = time.monotonic() - t0
        assert r.returncode == 0, r.stderr
        return wall_s, r

    # the same run against a database that answers and against the hole, in turns (so that a load
    # on the machine weighs on both alike): the bound is the faster answered run plus one second
    base, held = [], []
    with BlackHole() as hole:
        url = f"postgresql://tiltlab@127.0.0.1:{hole.port}/tiltlab"
        for i in range(3):
            base.append(timed(f"base{i}", db_url)[0])
            held.append(timed("held" if i == 0 else f"held{i}", url))
        assert hole.accepted  # the index did try this database: the run was not spared the hang
    baseline_s = min(base)
    wall_s, r = min(held, key=lambda x: x[0])
    assert wall_s < baseline_s + 1.0, f"{wall_s:.2f} s against {baseline_s:.2f} s with a database that answers"
    assert f"run history {url} not updated" in r.stderr and "tiltlab runs --rebuild" in r.stderr
    assert "Traceback" not in r.stderr
    rebuilt = cli(["runs", "--rebuild", "--out", "held", "--db", db_url, "--format", "json"], tmp_path)
    assert rebuilt.returncode == 0, rebuilt.stderr
    held = [x for x in json.loads(rebuilt.stdout) if "/held/" in x["run_dir"]]
    assert [(x["procedure"], x["status"], [a["axis"] for a in x["axes"]]) for x in held] == [("hole", "completed", ["y"])]
