"""The live station page of `tiltlab run … --serve [HOST:]PORT` (docs/console.md).

`LivePage` is a runtime Observer (engine/core/run/executor.py): on the scan thread it only copies what it hears
(state, step, pose, the latest IMU reading, interlock values, faults, measurements) into a snapshot
under a lock, which costs microseconds a tick. `ConsoleServer` serves the page, its script and the
snapshots from its own thread with aiohttp: `GET /events` is a server-sent-event stream of snapshots
(at most 5 a second, only when something changed), `POST /api/control` pauses, resumes or aborts
through the Executor's own request methods, the path SIGINT/SIGUSR1/SIGUSR2 take. Any number of
read-only viewers may watch; a control request must carry the token printed at start. Every request
whose `Host` is not the address or name the server was bound to is refused (421, engine/app/host_header.py:
a DNS-rebinding page must not read the snapshot).

Each measurement's verdict is decided off the scan thread, as soon as its event arrives: the tail of
samples.rec (flushed before the event is written) through reports/analysis/measurements.analyse_measurement, the
same function the report uses, so the page shows the verdict the report will give.
"""

from __future__ import annotations

import asyncio
import collections
import errno
import json
import math
import secrets
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from importlib import resources
from pathlib import Path

from tiltlab.engine.app.host_header import HostPolicy
from tiltlab.engine.app.progress import Estimate

FRAMES = ("outer", "middle", "inner")
PLOT_WINDOW_S = 600.0  # the live plot shows the last ten minutes of station time ...
PLOT_POINTS = 300  # ... in at most this many points per axis (bucket means)
PUSH_PERIOD_S = 0.2
ASSETS = ("console.html", "console.js", "console.css")
CONTENT_TYPES = {".html": "text/html", ".js": "text/javascript", ".css": "text/css"}
CSP = "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; connect-src 'self'"


class ServeSpecError(ValueError):
    pass


def parse_spec(spec: str) -> tuple[str, int]:
    """`PORT`, `:PORT`, `HOST:PORT` or `[IPv6]:PORT` → (host, port); the host is 127.0.0.1 unless given."""
    s = str(spec).strip()
    host = "127.0.0.1"
    if s.startswith("["):
        end = s.find("]")
        if end < 0 or s[end + 1:end + 2] != ":":
            raise ServeSpecError(f"--serve {spec!r}: expected [HOST:]PORT, e.g. 8765 or 127.0.0.1:8765")
        host, port_text = s[1:end], s[end + 2:]
    elif ":" in s:
        h, port_text = s.rsplit(":", 1)
        host = h or host
    else:
        port_text = s
    try:
        port = int(port_text)
    except ValueError:
        raise ServeSpecError(f"--serve {spec!r}: the port must be a number (0 picks a free one)") from None
    if not 0 <= port <= 65535:
        raise ServeSpecError(f"--serve {spec!r}: the port must be between 0 and 65535")
    return host, port


def downsample(points, window_s: float = PLOT_WINDOW_S, n: int = PLOT_POINTS) -> dict:
    """The last `window_s` of (t, x, y, z) points as at most `n` bucket means per axis, equal in time."""
    pts = [p for p in points if all(math.isfinite(v) for v in p)]
    if not pts:
        return {"t": [], "x": [], "y": [], "z": []}
    t_end = pts[-1][0]
    pts = [p for p in pts if p[0] >= t_end - window_s]
    if len(pts) <= n:
        cols = list(zip(*pts))
        return {"t": list(cols[0]), "x": list(cols[1]), "y": list(cols[2]), "z": list(cols[3])}
    t0 = pts[0][0]
    width = (t_end - t0) / n or 1.0
    sums: dict[int, list[float]] = {}
    for p in pts:
        k = min(int((p[0] - t0) / width), n - 1)
        acc = sums.setdefault(k, [0.0, 0.0, 0.0, 0.0, 0])
        for i in range(4):
            acc[i] += p[i]
        acc[4] += 1
    out = {"t": [], "x": [], "y": [], "z": []}
    for k in sorted(sums):
        acc = sums[k]
        for i, key in enumerate(("t", "x", "y", "z")):
            out[key].append(acc[i] / acc[4])
    return out


def relative_plot(points, reference: dict | None) -> dict:
    """The plot's data: during a measurement, its points from the start of its before window in µg
    relative to that window's mean (so far, while it is recorded), so a µg step shows at its size;
    otherwise the last minutes in g. `unit` and `reference` say which."""
    if reference is None:
        return {**downsample(points), "unit": "g", "reference": None}
    t0 = reference["t0"]
    pts = [p for p in points if p[0] >= t0 and all(math.isfinite(v) for v in p)]
    mean = reference.get("mean_g")
    if mean is None:  # the before window is being recorded: its mean so far
        mean = [sum(p[i] for p in pts) / len(pts) for i in (1, 2, 3)] if pts else [0.0, 0.0, 0.0]
    plot = downsample(pts)
    for i, a in enumerate(("x", "y", "z")):
        plot[a] = [(v - mean[i]) * 1e6 for v in plot[a]]
    return {**plot, "unit": "µg", "reference": f"measurement #{reference['measurement']}'s before window mean"}


def measurement_verdicts(run_dir: Path, rec: dict, rate: float | None) -> dict:
    """{axis: {verdict, ratio, difference_g, expected_g, sigma_g}} of one measurement event (`run_dir`:
    the folder of the samples.rec to judge it on: a unit's own, on a station with several)."""
    # start-up: the analysis (numpy) is imported in the verdicts' worker thread, not before the run
    from tiltlab.reports.analysis.measurements import analyse_measurement
    from tiltlab.reports.analysis.samples import tail_samples

    samples = tail_samples(Path(run_dir), float(rec["before"][0]) - 1.0)
    m = analyse_measurement(rec, samples, rate)
    return {a: {"verdict": r.verdict, "ratio": _num(r.ratio), "difference_g": _num(r.difference_g),
                "expected_g": _num(r.expected_g), "sigma_g": _num(r.sigma_g)}
            for a, r in m.results.items() if a in m.planned.axes}


def _num(v):
    return None if v is None or not math.isfinite(v) else float(v)


class LivePage:
    """The run as the page shows it (module docstring); an Observer of the runtime."""

    tick_every = 32
    tick_seconds = 0.05

    def __init__(self, proc, station, duration_s: float | None):
        self.lock = threading.Lock()
        self.version = 0
        self.token = secrets.token_urlsafe(18)
        self.est = Estimate(proc, duration_s)
        self.rate = station.imu_rate
        self.ex = None
        self.run_dir: Path | None = None
        self.points: collections.deque = collections.deque(maxlen=20000)
        self.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tiltlab-verdicts")
        self.static = {
            "procedure": proc.name, "title": getattr(proc, "title", None) or proc.name,
            "station": station.name, "duration_s": duration_s, "simulated": station.simulated,
            "steps": [{"index": s.index, "line": s.loc.line, "text": s.text} for s in proc.steps],
            "interlocks": [],
        }
        # a station with several units (`imus:`): a column per unit, each judged on its own samples
        # (the first unit's are the run folder's samples.rec, the others' units/<name>/)
        self.units = [(v.unit_name, v.unit, v.imu_rate, "." if k == 0 else f"units/{v.unit_name}")
                      for k, v in enumerate(station.units)]
        if self.units:
            self.static["units"] = [{"name": n, "unit": sn} for n, sn, _, _ in self.units]
        self.live = {
            "state": "idle", "step": None, "done_steps": [], "t": None, "fraction": 0.0, "eta_s": None,
            "pose_deg": None, "imu": None, "interlocks": [], "faults": [], "measurements": [],
            "logs": [], "ended": None, "run_dir": None, "control_ready": False, "recording": None,
        }
        if self.units:
            self.live["units"] = []
        self.reference: dict | None = None  # the current measurement's before window (the executor's)

    # ---- Observer

    def _changed(self) -> None:
        self.version += 1

    def open_run(self, run_dir) -> None:
        with self.lock:
            self.run_dir = Path(run_dir)
            self.live["run_dir"] = str(self.run_dir)
            self._changed()

    def state(self, old, new, reason) -> None:
        with self.lock:
            self.live["state"] = new
            if new in ("completed", "aborted", "faulted"):
                self.live["ended"] = {"status": new, "reason": reason}
            self._changed()

    def step_start(self, step) -> None:
        with self.lock:
            self.est.step = step.index
            self.live["step"] = step.index
            self._changed()

    def step_end(self, step) -> None:
        with self.lock:
            self.live["done_steps"].append(step.index)
            self._changed()

    def tick(self, ex) -> None:
        img = ex.img
        interlocks = []
        # the executor's compiled interlocks and the armed ones (imu.* ones arm with the IMU's first sample)
        armed = {item[1] for item in getattr(ex, "_active", ())}
        for item in getattr(ex, "interlocks", ()):  # (condition, text, …)
            cond, text = item[0], item[1]
            try:
                ok = bool(cond(img))
            except Exception:  # an interlock that cannot be evaluated yet (no IMU sample) is unknown
                ok = None
            interlocks.append({"text": text, "ok": ok, "armed": text in armed})
        with self.lock:
            self.ex = ex
            self.live["control_ready"] = True
            self.est.seen(img.t)
            self.live["t"] = img.t
            self.live["fraction"] = self.est.fraction
            self.live["eta_s"] = self.est.eta_wall()
            self.live["pose_deg"] = {f: math.degrees(a) for f, a in zip(FRAMES, (img.outer, img.middle, img.inner))}
            self.live["imu"] = {"on": img.imu_on, "alive": img.alive, "samples": img.samples,
                                "x": _num(img.ax), "y": _num(img.ay), "z": _num(img.az), "temp": _num(img.temp)}
            self.live["interlocks"] = interlocks
            if self.units:
                self.live["units"] = self._unit_readings(ex)
            rec = getattr(ex, "recording", None)
            self.live["recording"] = dict(rec) if rec else None
            ref = getattr(ex, "reference", None)
            self.reference = dict(ref) if ref else None
            if not self.static["interlocks"]:
                self.static["interlocks"] = [i["text"] for i in interlocks]
            if img.imu_on and img.samples:
                self.points.append((img.t, img.ax, img.ay, img.az))
            self._changed()

    def _unit_readings(self, ex) -> list[dict]:
        """Each unit's column: the first is the executor's own IMU, the others its other_units (the
        first, once it failed under `on_unit_fault: continue`, as other_units kept it)."""
        img = ex.img
        first = self.units[0]
        others = getattr(ex, "other_units", None)
        gone = others.first if others is not None else None
        if gone is not None:
            out = [{"name": gone.name, "unit": gone.serial, "on": False, "alive": False, "samples": gone.samples,
                    "lost": gone.lost, **{a: _num(v) for a, v in zip("xyz", gone.last_g)}}]
        else:
            out = [{"name": first[0], "unit": first[1], "on": img.imu_on, "alive": img.alive,
                    "samples": img.samples, "lost": None, "x": _num(img.ax), "y": _num(img.ay), "z": _num(img.az)}]
        for u in (others.units if others is not None else ()):
            out.append({"name": u.name, "unit": u.serial, "on": u.running, "alive": u.alive, "samples": u.samples,
                        "lost": u.lost, **{a: _num(v) for a, v in zip("xyz", u.last_g)}})
        return out

    def event(self, rec) -> None:
        ev = rec.get("event")
        if ev == "fault":
            with self.lock:
                self.live["faults"].append({"t": rec.get("t"), "source": rec.get("source"), "reason": rec.get("reason")})
                self._changed()
        elif ev == "log":
            with self.lock:
                self.live["logs"] = (self.live["logs"] + [{"t": rec.get("t"), "message": rec.get("message")}])[-20:]
                self._changed()
        elif ev == "measurement":
            entry = {"id": rec["id"], "step": rec["step"], "repeat": rec["repeat"], "label": rec.get("label"),
                     "axes": list(rec["axes"]), "expected_g": {a: rec["expected_g"][a] for a in rec["axes"]},
                     "verdict": None}
            own = rec.get("units") or {}
            if self.units:
                entry["units"] = {name: {"expected_g": {a: own[name]["expected_g"][a] for a in rec["axes"]},
                                         "lost": bool(own[name].get("lost")), "verdict": None}
                                  for name, *_ in self.units if name in own}
            with self.lock:
                self.live["measurements"].append(entry)
                self._changed()
            if self.run_dir is not None:
                self.worker.submit(self._decide, entry, dict(rec))
                for name, _, rate, folder in self.units:
                    if name in entry.get("units", {}) and not entry["units"][name]["lost"]:
                        unit_rec = {**rec, "expected_g": dict(own[name]["expected_g"])}
                        self.worker.submit(self._decide_unit, entry["units"][name], unit_rec, folder, rate)

    def _decide(self, entry: dict, rec: dict) -> None:
        try:
            verdict = measurement_verdicts(self.run_dir, rec, self.rate)
        except Exception as e:  # the report decides it anyway; the page says why it could not
            verdict = {a: {"verdict": f"not decided here ({type(e).__name__})"} for a in entry["axes"]}
        with self.lock:
            entry["verdict"] = verdict
            self._changed()

    def _decide_unit(self, entry: dict, rec: dict, folder: str, rate: float) -> None:
        try:
            verdict = measurement_verdicts(self.run_dir / folder, rec, rate)
        except Exception as e:  # the report decides it anyway; the page says why it could not
            verdict = {a: {"verdict": f"not decided here ({type(e).__name__})"} for a in rec["axes"]}
        with self.lock:
            entry["verdict"] = verdict
            self._changed()

    # ---- what the server hands out

    def snapshot(self) -> tuple[int, dict]:
        with self.lock:
            data = {"static": self.static, "live": json.loads(json.dumps(self.live)),
                    "plot": relative_plot(list(self.points), self.reference)}
            return self.version, data

    def control(self, action: str) -> tuple[int, str]:
        """(HTTP status, message) of a pause/resume/abort request (the token already checked)."""
        with self.lock:
            ex, ended = self.ex, self.live["ended"]
        if ended is not None:
            return 409, f"the run has ended ({ended['status']})"
        if ex is None:
            return 409, "the run has not started yet"
        if action == "pause":
            ex.request_pause()
            return 200, "pause requested: the run pauses at the end of the current step"
        if action == "resume":
            ex.request_resume()
            return 200, "resume requested"
        if action == "abort":
            ex.request_abort("aborted from the live station page", "operator")
            return 200, "abort requested: the station goes to its safe state"
        return 400, f"unknown action {action!r} (pause, resume or abort)"

    def close(self) -> None:
        self.worker.shutdown(wait=True)


def _web():
    """aiohttp's `web`, imported by the server's own thread when it starts: a process that makes a
    LivePage or checks --serve and serves nothing (a file that fails its check) never loads it."""
    # start-up: aiohttp is heavy: loaded only by a server that starts
    from aiohttp import web

    return web


class ConsoleServer:
    """aiohttp on its own thread and event loop; `start()` returns once the socket is bound."""

    def __init__(self, page: LivePage, host: str, port: int):
        self.page, self.host, self.port = page, host, port
        self.loop: asyncio.AbstractEventLoop | None = None
        self.thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._stopping: asyncio.Event | None = None
        self.hosts: HostPolicy | None = None  # known once the socket is bound (its port, its addresses)
        self.assets = {name: resources.files("tiltlab.engine.app").joinpath("data", name).read_bytes() for name in ASSETS}

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> None:
        self.thread = threading.Thread(target=self._main, name="tiltlab-console", daemon=True)
        self.thread.start()
        self._ready.wait(30)
        if isinstance(self._error, OSError) and self._error.errno in (errno.EADDRINUSE, errno.EACCES):
            # aiohttp's own text ("error while attempting to bind on address …") reads as an error in tiltlab
            why = "is in use (another program listens there)" if self._error.errno == errno.EADDRINUSE \
                else "may not be used by this user"
            raise OSError(self._error.errno, f"--serve: port {self.port} on {self.host} {why}; "
                          "give another port, or --serve 0 for a free one") from None
        if self._error is not None:
            raise self._error
        if not self._ready.is_set():
            raise OSError("the live page's server did not start within 30 s")

    def stop(self) -> None:
        if self.loop is not None and self._stopping is not None:
            self.loop.call_soon_threadsafe(self._stopping.set)
        if self.thread is not None:
            self.thread.join(10)

    def _main(self) -> None:
        self.loop = asyncio.new_event_loop()
        try:
            self.loop.run_until_complete(self._serve())
        except BaseException as e:  # a bind error reaches start() through _error
            self._error = e
            self._ready.set()
        finally:
            self.loop.close()

    async def _serve(self) -> None:
        web = _web()
        self._stopping = asyncio.Event()
        app = web.Application(middlewares=[self._host_guard()])
        app.router.add_get("/", self._asset("console.html"))
        for name in ASSETS:
            app.router.add_get(f"/{name}", self._asset(name))
        app.router.add_get("/api/state", self._state)
        app.router.add_get("/events", self._events)
        app.router.add_post("/api/control", self._control)
        runner = web.AppRunner(app, access_log=None, handle_signals=False, shutdown_timeout=1.0)
        await runner.setup()
        site = web.TCPSite(runner, self.host, self.port)
        await site.start()
        sockets = list(site._server.sockets) if site._server and site._server.sockets else []
        if sockets:
            self.port = sockets[0].getsockname()[1]
        self.hosts = HostPolicy(self.host, self.port, [s.getsockname()[0] for s in sockets])
        self._ready.set()
        await self._stopping.wait()
        await asyncio.sleep(2 * PUSH_PERIOD_S)  # the last snapshot (the run's end) reaches the viewers
        await runner.cleanup()

    @property
    def reachable_from_others(self) -> bool:
        return self.hosts is not None and self.hosts.reachable_from_others

    def _host_guard(self):
        """aiohttp middleware: a request is answered only if its Host is this server's (module docstring)."""
        web = _web()
        @web.middleware
        async def guard(request, handler):
            sockname = request.transport.get_extra_info("sockname") if request.transport is not None else None
            hosts = request.headers.getall("Host", [])
            if len(hosts) != 1 or self.hosts is None or not self.hosts.allows(hosts[0], sockname[0] if sockname else None):
                return web.Response(status=421, text=f"421 Misdirected Request: this is the live page at {self.url}; "
                                                     "it answers only requests addressed to it (their Host)\n")
            return await handler(request)
        return guard

    def _asset(self, name: str):
        web = _web()
        body = self.assets[name]
        ctype = CONTENT_TYPES[Path(name).suffix]

        async def handler(request):
            return web.Response(body=body, content_type=ctype, charset="utf-8",
                                headers={"Content-Security-Policy": CSP, "Cache-Control": "no-store",
                                         "X-Content-Type-Options": "nosniff"})
        return handler

    async def _state(self, request):
        web = _web()
        _, data = self.page.snapshot()
        return web.json_response(data, headers={"Cache-Control": "no-store"})

    async def _events(self, request):
        web = _web()
        resp = web.StreamResponse(headers={"Content-Type": "text/event-stream", "Cache-Control": "no-store",
                                           "X-Accel-Buffering": "no"})
        await resp.prepare(request)
        sent = -1
        try:
            while True:
                version = self.page.version
                if version != sent:
                    sent, data = self.page.snapshot()
                    await resp.write(b"data: " + json.dumps(data, allow_nan=False).encode() + b"\n\n")
                if self._stopping.is_set() and sent == self.page.version:
                    break
                await asyncio.sleep(PUSH_PERIOD_S)
        except (ConnectionResetError, asyncio.CancelledError):
            pass
        return resp

    async def _control(self, request):
        web = _web()
        auth = request.headers.get("Authorization", "")
        given = auth[7:] if auth.startswith("Bearer ") else ""
        if not given or not secrets.compare_digest(given, self.page.token):
            return web.json_response({"ok": False, "message": "this viewer has no control token (read-only)"},
                                     status=403)
        try:
            body = await request.json()
            action = str(body.get("action", ""))
        except (ValueError, AttributeError):
            return web.json_response({"ok": False, "message": 'expected JSON {"action": "pause|resume|abort"}'},
                                     status=400)
        status, message = self.page.control(action)
        return web.json_response({"ok": status == 200, "message": message}, status=status)


@contextmanager
def serving(spec: str | None, proc, station, duration_s, echo=print, warn=None):
    """The live page for the duration of the block (None when `spec` is None); `warn` (default: stderr)
    gets the warning about a page that other machines can reach."""
    warn = warn or (lambda message: print(message, file=sys.stderr))
    if not spec:
        yield None
        return
    host, port = parse_spec(spec)
    page = LivePage(proc, station, duration_s)
    server = ConsoleServer(page, host, port)
    server.start()
    echo(f"live page: {server.url} (view only)")
    echo(f"control:   {server.url}#token={page.token}")
    if server.reachable_from_others:
        warn(f"warning: the live page is reachable from other machines (bound to {host}): anyone who can reach "
             f"port {server.port} can watch, and the control token travels in clear (plain HTTP) with every "
             "button pressed; --serve without a host keeps it to this machine (docs/console.md)")
    try:
        yield page
    finally:
        server.stop()
        page.close()
