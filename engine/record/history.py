"""The run history (docs/history.md): an index of every run, in SQLite or PostgreSQL.

Each run is indexed twice by `tiltlab run`: when its journal's `run_start` is written (status
`running`) and after its reports are written (its status, times and, from result.json, the per-axis
resolution brackets and any calibration parameters); a `tiltlab resume` that runs nothing indexes the
folder as it finds it. The run folder stays the record; the index is a copy that `tiltlab runs
--rebuild` makes again from the folders, so nothing is lost when the database is, and a run never
waits long for it: the Indexer writes from a thread of its own, with short timeouts, and the run waits
for it at its end for RUN_WAIT_S at most.

Identity. A run's key is derived from its journal's first `run_start` (wall time to the millisecond,
station, procedure and its sha256): the same key whether it is indexed at start, at end, after a
resume or by a rebuild from a copied folder, so a run is stored once wherever it is indexed from.
Writes are upserts on that key, each in its own transaction: several stations writing to one
PostgreSQL at once neither lose nor duplicate a run.

The database: `TILTLAB_DB`, else the station's `database:` setting, else `tiltlab.sqlite` in the
runs folder. A `postgresql://` URL uses psycopg 3; anything else is a SQLite file path. The schema
carries its version (table `schema_version`); `connect` applies the missing migrations under a lock.
"""

from __future__ import annotations

import collections
import hashlib
import json
import os
import socket
import sqlite3
import threading
from dataclasses import asdict, dataclass, field, replace
from datetime import date, datetime, timedelta, timezone
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

SQLITE_NAME = "tiltlab.sqlite"
ENV = "TILTLAB_DB"
AXES = ("x", "y", "z")
PG_LOCK_KEY = 0x7417_1AB0  # pg_advisory_xact_lock key: one migrator at a time across stations

# Each migration: (version it brings the schema to, statements). Never edit a released one: add one.
MIGRATIONS: list[tuple[int, list[str]]] = [
    (1, [
        """CREATE TABLE runs (
            run_key TEXT PRIMARY KEY,
            run_dir TEXT NOT NULL,
            procedure TEXT,
            procedure_sha256 TEXT,
            station TEXT,
            unit TEXT,
            operator TEXT,
            status TEXT NOT NULL,
            reason TEXT,
            started_at TEXT,
            ended_at TEXT,
            station_time_s DOUBLE PRECISION,
            samples INTEGER,
            last_completed_step INTEGER,
            seed INTEGER,
            tiltlab_version TEXT,
            host TEXT,
            indexed_at TEXT NOT NULL
        )""",
        "CREATE INDEX runs_unit ON runs (unit, started_at)",
        "CREATE INDEX runs_started ON runs (started_at)",
    ]),
    (2, [
        """CREATE TABLE run_axes (
            run_key TEXT NOT NULL REFERENCES runs (run_key) ON DELETE CASCADE,
            axis TEXT NOT NULL,
            lower_g DOUBLE PRECISION,
            upper_g DOUBLE PRECISION,
            monotone INTEGER,
            statement TEXT,
            PRIMARY KEY (run_key, axis)
        )""",
        "ALTER TABLE runs ADD COLUMN calibration TEXT",
    ]),
]
SCHEMA_VERSION = MIGRATIONS[-1][0]

RUN_COLUMNS = ("run_key", "run_dir", "procedure", "procedure_sha256", "station", "unit", "operator", "status",
               "reason", "started_at", "ended_at", "station_time_s", "samples", "last_completed_step", "seed",
               "tiltlab_version", "host", "indexed_at", "calibration")


class HistoryError(RuntimeError):
    """The database cannot be reached or is newer than this tiltlab; the message says which."""


@dataclass
class AxisFigure:
    axis: str
    lower_g: float | None
    upper_g: float | None
    monotone: bool | None = None
    statement: str | None = None


@dataclass
class RunRecord:
    """One row of `runs` (and its `run_axes`)."""

    run_key: str
    run_dir: str
    procedure: str | None = None
    procedure_sha256: str | None = None
    station: str | None = None
    unit: str | None = None
    operator: str | None = None
    status: str = "running"
    reason: str | None = None
    started_at: str | None = None
    ended_at: str | None = None
    station_time_s: float | None = None
    samples: int | None = None
    last_completed_step: int | None = None
    seed: int | None = None
    tiltlab_version: str | None = None
    host: str | None = None
    indexed_at: str = ""
    calibration: dict | None = None
    axes: list[AxisFigure] = field(default_factory=list)

    def as_json(self) -> dict:
        return asdict(self)


# ------------------------------------------------------------------ records from run folders


def run_key(first_start: dict, unit_name: str | None = None) -> str:
    """The run's identity from its first run_start record (module docstring); on a station with several
    units (`imus:`) one per unit, its name under `imus:` joined to the rest."""
    parts = [str(first_start.get(k) or "") for k in ("wall", "station", "procedure", "procedure_sha256")]
    if unit_name is not None:
        parts.append(unit_name)
    return hashlib.sha256("\x1f".join(parts).encode("utf-8")).hexdigest()[:32]


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _first_start(journal: Path) -> dict | None:
    """The first run_start of a journal (its first line, unless the file was tampered with)."""
    try:
        with open(journal, encoding="utf-8", errors="replace") as f:
            for line in f:
                try:
                    rec = json.loads(line)
                except ValueError:
                    continue
                if isinstance(rec, dict) and rec.get("event") == "run_start":
                    return rec
    except OSError:
        return None
    return None


def record_at_start(run_dir: Path, start: dict) -> RunRecord | None:
    """The row of a run that has just started; `start` is the run_start the journal got (on a resume,
    the key still comes from the folder's first run_start)."""
    first = _first_start(Path(run_dir) / "journal.jsonl") or start
    return RunRecord(
        run_key=run_key(first), run_dir=str(Path(run_dir).resolve()), procedure=start.get("procedure"),
        procedure_sha256=start.get("procedure_sha256"), station=start.get("station"), unit=start.get("unit") or first.get("unit"),
        operator=start.get("operator"), status="running", started_at=first.get("wall"), seed=start.get("seed"),
        tiltlab_version=start.get("tiltlab_version"), host=socket.gethostname(), indexed_at=_now())


def per_unit(rec: RunRecord | None, first: dict, result: dict | None = None) -> list[RunRecord]:
    """The rows of a run: one, or on a station with several units (run_start's `units`) one per unit,
    each keyed by its unit's name, with its serial, its own bracket per axis and calibration (result.json
    `duts.<name>`)."""
    if rec is None:
        return []
    units = first.get("units")
    if not isinstance(units, dict) or not units:
        return [rec]
    duts = (result or {}).get("duts") or {}
    out = []
    for name, info in units.items():
        dut = duts.get(name) if isinstance(duts.get(name), dict) else {}
        axes = [AxisFigure(a, r.get("lower_g"), r.get("upper_g"), r.get("monotone"), r.get("statement"))
                for a, r in (dut.get("resolution") or {}).items() if isinstance(r, dict)]
        cal = dut.get("calibration")
        out.append(replace(rec, run_key=run_key(first, name), unit=(info or {}).get("unit"), axes=axes,
                           calibration=cal if isinstance(cal, dict) and cal else None))
    return out


def records_at_start(run_dir: Path, start: dict) -> list[RunRecord]:
    """record_at_start's row, or one per unit (per_unit)."""
    first = _first_start(Path(run_dir) / "journal.jsonl") or start
    return per_unit(record_at_start(run_dir, start), first)


def records_from_folder(run_dir: str | Path) -> list[RunRecord]:
    """record_from_folder's row, or one per unit (per_unit)."""
    rec = record_from_folder(run_dir)
    if rec is None:
        return []
    first = _first_start(Path(run_dir) / "journal.jsonl") or {}
    return per_unit(rec, first, _read_result(Path(run_dir)))


def record_from_folder(run_dir: str | Path) -> RunRecord | None:
    """The row of a run folder as it is on disk (journal and, when present, result.json); None when
    the folder has no journal with a run_start."""
    # start-up: the run folder's readers bring numpy, which `tiltlab runs` never needs
    from tiltlab.engine.record.run_folder import is_busy, read_journal

    run_dir = Path(run_dir)
    journal = run_dir / "journal.jsonl"
    if not journal.is_file():
        return None
    events = read_journal(journal)
    starts = [e for e in events if e.get("event") == "run_start"]
    if not starts:
        return None
    first, last_start = starts[0], starts[-1]
    last_index = max(i for i, e in enumerate(events) if e.get("event") == "run_start")
    ends = [e for e in events[last_index:] if e.get("event") == "run_end"]
    end = ends[-1] if ends else None
    if end is not None:
        status, reason = str(end.get("status")), end.get("reason")
    elif is_busy(run_dir):
        status, reason = "running", None
    else:
        status, reason = "incomplete", "the journal has no run_end: the run was killed"
    rec = RunRecord(
        run_key=run_key(first), run_dir=str(run_dir.resolve()), procedure=first.get("procedure"),
        procedure_sha256=first.get("procedure_sha256"), station=first.get("station"),
        unit=next((s.get("unit") for s in reversed(starts) if s.get("unit")), None),
        operator=last_start.get("operator") or first.get("operator"), status=status, reason=reason,
        started_at=first.get("wall"), ended_at=end.get("wall") if end else (events[-1].get("wall") if status != "running" else None),
        station_time_s=float(events[-1].get("t", 0.0)), samples=end.get("samples") if end else None,
        last_completed_step=end.get("last_completed_step") if end else None, seed=first.get("seed"),
        tiltlab_version=last_start.get("tiltlab_version"), host=socket.gethostname(), indexed_at=_now())
    result = _read_result(run_dir)
    if result is not None:
        for axis, r in (result.get("resolution") or {}).items():
            if isinstance(r, dict):
                rec.axes.append(AxisFigure(axis, r.get("lower_g"), r.get("upper_g"), r.get("monotone"), r.get("statement")))
        if not rec.operator:  # the report's own choice: --operator, else $TILTLAB_OPERATOR / $USER at run time
            rec.operator = (result.get("header") or {}).get("operator")
        cal = result.get("calibration")
        if isinstance(cal, dict) and cal:
            rec.calibration = cal
    return rec


def _read_result(run_dir: Path) -> dict | None:
    try:
        data = json.loads((run_dir / "result.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def run_folders(root: str | Path) -> list[Path]:
    """Every run folder (a folder with a journal.jsonl) under `root`, the root itself included."""
    root = Path(root)
    if not root.is_dir():
        return []
    return sorted({p.parent for p in root.rglob("journal.jsonl") if p.is_file()})


# ------------------------------------------------------------------ figures as the listings give them


def ug(v) -> str:
    return "—" if v is None else f"{v * 1e6:.3g}"


def bracket(a: AxisFigure) -> str:
    """`(lower, upper]` in µg, the form the report gives a resolution bracket in."""
    if a.lower_g is None and a.upper_g is None:
        return "none"
    return f"({ug(a.lower_g)}, {ug(a.upper_g)}]"


def calibration_values(cal: dict | None, prefix: str = "") -> dict[str, float]:
    """The numeric leaves of result.json's `calibration`, as `path.to.value: number`."""
    out: dict[str, float] = {}
    if isinstance(cal, dict):
        for k, v in cal.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, bool):
                continue
            if isinstance(v, (int, float)):
                out[key] = float(v)
            elif isinstance(v, dict):
                out.update(calibration_values(v, key))
            elif isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v) and len(v) <= 9:
                for i, x in enumerate(v):
                    out[f"{key}[{i}]"] = float(x)
    return out



# ------------------------------------------------------------------ where the database is


def database_url(runs_dir: str | Path = "runs", station=None, explicit: str | None = None) -> str:
    """`explicit` (a --db option), else TILTLAB_DB, else the station's `database:`, else the SQLite file
    in the runs folder."""
    for candidate in (explicit, os.environ.get(ENV), getattr(station, "database", None)):
        if candidate:
            return str(candidate)
    return str(Path(runs_dir) / SQLITE_NAME)


def is_postgres(url: str) -> bool:
    return url.startswith(("postgresql://", "postgres://"))


def describe(url: str) -> str:
    """The URL without its password, for messages."""
    if is_postgres(url):
        p = urlsplit(url)
        if p.password:
            netloc = p.netloc.replace(f":{p.password}@", ":***@")
            return urlunsplit(p._replace(netloc=netloc))
    return url


# ------------------------------------------------------------------ the database


class History:
    """One connection to the index; use as a context manager. All writes are upserts on run_key."""

    def __init__(self, url: str, *, connect_timeout_s: int = 10, statement_timeout_s: float | None = None,
                 busy_timeout_s: float = 30.0):
        """`connect_timeout_s`: PostgreSQL's connection (libpq takes 2 s at least); `statement_timeout_s`:
        each PostgreSQL statement, a lock wait included (None: the server's setting); `busy_timeout_s`:
        how long a SQLite write waits for another writer's lock."""
        self.url = url
        self.pg = is_postgres(url)
        try:
            if self.pg:
                import psycopg  # start-up: optional (PostgreSQL only), and heavy: only for a postgresql:// URL

                # autocommit: each `transaction()` below is a real BEGIN/COMMIT (in psycopg's default
                # mode a read would leave a transaction open and every later one a mere savepoint)
                self.conn = psycopg.connect(url, connect_timeout=connect_timeout_s, autocommit=True)
                if statement_timeout_s is not None:  # set_config, not SET: SET takes no parameter
                    try:
                        self.conn.execute("SELECT set_config('statement_timeout', %s, false)",
                                          (str(max(1, round(statement_timeout_s * 1000))),))
                    except BaseException:
                        self.conn.close()
                        raise
            else:
                Path(url).parent.mkdir(parents=True, exist_ok=True)
                # autocommit mode: every transaction is opened explicitly (BEGIN IMMEDIATE), so two
                # writers on one file wait for each other instead of failing on a lock upgrade
                self.conn = sqlite3.connect(url, timeout=busy_timeout_s, isolation_level=None)
                self.conn.execute("PRAGMA foreign_keys = ON")
        except Exception as e:  # psycopg.OperationalError, sqlite3.OperationalError, OSError
            raise HistoryError(f"cannot open the run history {describe(url)}: {e}".strip()) from None
        self.migrate()

    def __enter__(self) -> "History":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:
            pass

    # ---- transactions

    def _sql(self, text: str) -> str:
        return text.replace("?", "%s") if self.pg else text

    def _begin(self):
        if self.pg:
            return self.conn.transaction()
        return _SqliteTx(self.conn)

    def _exec(self, text: str, args=()):
        return self.conn.execute(self._sql(text), args)

    # ---- schema

    def version(self) -> int:
        row = self._exec("SELECT max(version) FROM schema_version").fetchone()
        return int(row[0] or 0)

    def migrate(self) -> int:
        """Bring the schema to SCHEMA_VERSION; returns the version found before. Safe to run from
        several stations at once (PostgreSQL: an advisory lock; SQLite: BEGIN IMMEDIATE)."""
        with self._begin():
            if self.pg:
                self._exec("SELECT pg_advisory_xact_lock(?)", (PG_LOCK_KEY,))
            self._exec("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL, applied_at TEXT NOT NULL)")
            found = self.version()
            if found > SCHEMA_VERSION:
                raise HistoryError(f"the run history {describe(self.url)} has schema version {found}; this tiltlab "
                                   f"knows up to {SCHEMA_VERSION}: update tiltlab")
            for version, statements in MIGRATIONS:
                if version <= found:
                    continue
                for stmt in statements:
                    self._exec(stmt)
                self._exec("INSERT INTO schema_version (version, applied_at) VALUES (?, ?)", (version, _now()))
        return found

    # ---- writing

    def upsert(self, rec: RunRecord, *, final: bool = True) -> None:
        """Insert or update one run. `final=False` (the start of a run or of a resumed segment) leaves
        the run's per-axis figures as they are: only the end of a run knows them."""
        values = [getattr(rec, c) for c in RUN_COLUMNS]
        values[RUN_COLUMNS.index("calibration")] = json.dumps(rec.calibration) if rec.calibration else None
        cols = ", ".join(RUN_COLUMNS)
        marks = ", ".join("?" for _ in RUN_COLUMNS)
        updates = ", ".join(f"{c} = excluded.{c}" for c in RUN_COLUMNS if c != "run_key")
        with self._begin():
            self._exec(f"INSERT INTO runs ({cols}) VALUES ({marks}) "
                       f"ON CONFLICT (run_key) DO UPDATE SET {updates}", values)
            if final:
                self._exec("DELETE FROM run_axes WHERE run_key = ?", (rec.run_key,))
                for a in rec.axes:
                    self._exec("INSERT INTO run_axes (run_key, axis, lower_g, upper_g, monotone, statement) "
                               "VALUES (?, ?, ?, ?, ?, ?)",
                               (rec.run_key, a.axis, a.lower_g, a.upper_g,
                                None if a.monotone is None else int(bool(a.monotone)), a.statement))

    def rebuild(self, root: str | Path) -> list[RunRecord]:
        """Index every run folder under `root` again from what is on disk."""
        done = []
        for folder in run_folders(root):
            for rec in records_from_folder(folder):
                self.upsert(rec)
                done.append(rec)
        return done

    # ---- reading

    def runs(self, *, procedure=None, unit=None, station=None, status=None, since=None, until=None,
             limit: int | None = None) -> list[RunRecord]:
        """Runs, oldest first, filtered; `since`/`until` are ISO dates or times (UTC), inclusive."""
        where, args = [], []
        for col, value in (("procedure", procedure), ("unit", unit), ("station", station), ("status", status)):
            if value:
                where.append(f"{col} = ?")
                args.append(value)
        if since:
            where.append("started_at >= ?")
            args.append(since)
        if until:
            where.append("started_at < ?")
            args.append(_day_after(until))
        sql = f"SELECT {', '.join(RUN_COLUMNS)} FROM runs"
        if where:
            sql += " WHERE " + " AND ".join(where)
        sql += " ORDER BY started_at, run_key"
        rows = self._exec(sql, args).fetchall()
        if limit:
            rows = rows[-limit:]
        out = []
        axes = self._axes([r[0] for r in rows])
        for row in rows:
            d = dict(zip(RUN_COLUMNS, row))
            cal = d.pop("calibration")
            rec = RunRecord(**d, calibration=json.loads(cal) if cal else None)
            rec.axes = axes.get(rec.run_key, [])
            out.append(rec)
        return out

    def _axes(self, keys: list[str]) -> dict[str, list[AxisFigure]]:
        if not keys:
            return {}
        got: dict[str, list[AxisFigure]] = {}
        for i in range(0, len(keys), 500):
            chunk = keys[i:i + 500]
            rows = self._exec("SELECT run_key, axis, lower_g, upper_g, monotone, statement FROM run_axes "
                              f"WHERE run_key IN ({', '.join('?' for _ in chunk)}) ORDER BY run_key, axis",
                              chunk).fetchall()
            for key, axis, lo, hi, mono, statement in rows:
                got.setdefault(key, []).append(AxisFigure(axis, lo, hi, None if mono is None else bool(mono), statement))
        return got


def _day_after(until: str) -> str:
    """An inclusive `until`: a bare date covers that whole day."""
    if len(until) == 10:
        try:
            return (date.fromisoformat(until) + timedelta(days=1)).isoformat()
        except ValueError:
            return until
    return until + "\uffff"


class _SqliteTx:
    def __init__(self, conn):
        self.conn = conn

    def __enter__(self):
        self.conn.execute("BEGIN IMMEDIATE")
        return self

    def __exit__(self, exc_type, *exc):
        self.conn.execute("COMMIT" if exc_type is None else "ROLLBACK")
        return False


# ------------------------------------------------------------------ the observer of `tiltlab run`

# An index write is a copy of what the run folder holds (`tiltlab runs --rebuild` makes it again), so
# a database that is slow or has hung must not hold the run up: the writes go to a thread of their
# own, with short timeouts, and the run waits for them at its end for RUN_WAIT_S at most.
WRITE_CONNECT_TIMEOUT_S = 2  # libpq's shortest
WRITE_STATEMENT_TIMEOUT_S = 2.0
WRITE_BUSY_TIMEOUT_S = 2.0
RUN_WAIT_S = 0.5


class Indexer:
    """Indexes the run at its start (from the runtime's run_start event) and at its end (`finish`,
    once result.json is on disk). The rows are made where they are asked for (on the scan thread, the
    start row: the journal's first line) and written by a daemon thread, in order; `close` waits for
    them a bounded time and warns about every write that failed or has not ended. A database that
    cannot be reached costs a warning, never the run: `tiltlab runs --rebuild` indexes the folder
    later."""

    tick_every = 1 << 30  # it needs no ticks
    tick_seconds = 1e9

    def __init__(self, url: str, warn=None):
        self.url = url
        self.run_dir: Path | None = None
        self.warn = warn or (lambda msg: None)
        self.failed = False
        self.finished: Path | None = None
        self._cv = threading.Condition()
        self._queue: collections.deque[tuple[RunRecord, bool]] = collections.deque()
        self._writing = False
        self._thread: threading.Thread | None = None
        self._errors: list[str] = []

    def open_run(self, run_dir) -> None:
        self.run_dir = Path(run_dir)

    # the rest of the runtime's Observer interface (engine/core/run/executor.py): nothing to do
    def state(self, old, new, reason) -> None: ...
    def step_start(self, step) -> None: ...
    def step_end(self, step) -> None: ...
    def tick(self, ex) -> None: ...

    def event(self, rec: dict) -> None:
        if rec.get("event") == "run_start" and self.run_dir is not None:
            for row in records_at_start(self.run_dir, rec):
                self._write(row, final=False)

    def finish(self, run_dir=None) -> None:
        """The run's final row, from its journal and result.json (nothing of it is in report.html), once
        per folder: `tiltlab run` and `resume` call it as soon as result.json is written, while the
        figures are drawn (the row's database write then waits on no one), and again at the end, where
        it is a no-op or, when no summary came early, the first call."""
        folder = Path(run_dir) if run_dir is not None else self.run_dir
        if folder is not None and folder != self.finished:
            self.finished = folder
            for rec in records_from_folder(folder):
                self._write(rec, final=True)

    def _write(self, rec: RunRecord | None, final: bool) -> None:
        """Queue one row for the writer thread. A final row makes the run's rows still queued before it
        needless (it holds all they hold), so they are dropped: a hung database then costs one
        connection timeout, not one per row."""
        if rec is None:
            return
        with self._cv:
            if final:
                kept = [q for q in self._queue if q[0].run_key != rec.run_key]
                self._queue.clear()
                self._queue.extend(kept)
            self._queue.append((rec, final))
            if self._thread is None:
                # a daemon: a write still waiting for the database when the run ends must not keep the
                # process alive (the transaction it is in is then never committed: the row stays as it was)
                self._thread = threading.Thread(target=self._writer, name="tiltlab-history", daemon=True)
                self._thread.start()

    def _writer(self) -> None:
        """Writes the queue out, then ends: an idle thread would keep the report from forking its
        figures' second process (engine/base/forked.can_fork wants this process's only thread)."""
        while True:
            with self._cv:
                if not self._queue:
                    self._thread = None
                    self._cv.notify_all()
                    return
                rec, final = self._queue.popleft()
                self._writing = True
            error = None
            try:
                self._store(rec, final)
            except Exception as e:  # the run must go on; close() says so
                error = f"{type(e).__name__}: {e}".strip()
            with self._cv:
                self._writing = False
                if error is not None:
                    self.failed = True
                    if error not in self._errors:
                        self._errors.append(error)
                self._cv.notify_all()

    def _store(self, rec: RunRecord, final: bool) -> None:
        with History(self.url, connect_timeout_s=WRITE_CONNECT_TIMEOUT_S, statement_timeout_s=WRITE_STATEMENT_TIMEOUT_S,
                     busy_timeout_s=WRITE_BUSY_TIMEOUT_S) as h:
            h.upsert(rec, final=final)

    def wait(self, timeout_s: float) -> bool:
        """True once every queued row is written (or has failed); False if `timeout_s` passed first."""
        with self._cv:
            return self._cv.wait_for(lambda: not self._queue and not self._writing, timeout=max(0.0, timeout_s))

    def close(self, timeout_s: float = RUN_WAIT_S) -> bool:
        """The run's end: wait at most `timeout_s` for the rows, then warn once about each distinct
        failure and about rows not written yet. True when every row is in the database."""
        done = self.wait(timeout_s)
        with self._cv:
            errors, self._errors = self._errors, []
        for error in errors:
            self.warn(f"warning: run history {describe(self.url)} not updated ({error}); "
                      f"`tiltlab runs --rebuild` indexes the run folder later")
        if not done:
            self.failed = True
            self.warn(f"warning: run history {describe(self.url)} not updated within {timeout_s:g} s (the database "
                      f"has not answered); the run does not wait for it: `tiltlab runs --rebuild` indexes the "
                      f"run folder later")
        return done and not errors
