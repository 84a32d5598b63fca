"""The live station page (`tiltlab run … --serve`): driven in headless Chromium through a simulated run,
a pause from its button, a resume and an abort with its confirmation; a read-only viewer at the same
time; the control token required for every button."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import subprocess
import time
import urllib.error
import urllib.request

import pytest
from cdp import Browser, chromium_or_skip
from runtime_helpers import TILTLAB, journal_lines, serve_run, write_procedure

from tiltlab.engine.app.console_server import (
    LivePage,
    ServeSpecError,
    downsample,
    parse_spec,
)

STEPS = ("  - start imu\n"
         "  - move middle to 45 deg\n"
         "  - measure: step middle by $step\n    axes: [y]\n    dwell: 2 s\n"
         # 20 s at --pace 5: the page is read and paused within it (with room for a loaded machine's
         # slow browser), and it ends paused
         "  - wait 100 s\n"
         "  - wait 40 s\n"  # aborted from the page, never waited out
         "  - home\n")
PARAMS = "{step: 20 arcsec, dwell: 2 s, settle: 1 s, bound: 100 ug}"


def _post(url: str, body: dict, token: str | None):
    headers = {"Content-Type": "application/json"}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    req = urllib.request.Request(url + "api/control", data=json.dumps(body).encode(), headers=headers, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, json.load(r)
    except urllib.error.HTTPError as e:
        return e.code, json.load(e)


def _start(tmp_path):
    return serve_run(write_procedure(tmp_path, STEPS, name="live", params=PARAMS), tmp_path, pace=5)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_the_page_follows_a_run_and_its_buttons_pause_resume_and_abort_it(tmp_path):
    exe = chromium_or_skip()
    p, view, control = _start(tmp_path)
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/", view) and control.startswith(view + "#token=")
    token = control.split("#token=")[1]
    out_lines: list[str] = []

    async def drive():
        async with Browser(exe, str(tmp_path / "profile-control"), control) as page, \
                Browser(exe, str(tmp_path / "profile-viewer"), view) as viewer:
            await page.wait_js("document.getElementById('state').textContent === 'running'", 60, "running")
            assert await page.js("document.getElementById('role').textContent") == "control"
            # the page updates while the run goes: station time moves, the current step changes
            t1 = float(await page.wait_js("document.getElementById('t').textContent !== '—' && "
                                          "document.getElementById('t').textContent"))
            await asyncio.sleep(1.0)
            t2 = float(await page.js("document.getElementById('t').textContent"))
            assert t2 > t1
            assert await page.js("document.getElementById('procedure').textContent") == "live"
            # each measurement's verdict appears as soon as it is decided
            verdict = await page.wait_js(
                "(() => { const c = document.querySelector('#measurements tbody tr td:nth-child(7)');"
                " return c && c.textContent !== 'deciding…' && c.textContent; })()", 60, "a verdict")
            await page.wait_js("document.querySelector('#steps li.current')?.value === 4", 60, "step 4 current")
            assert await page.js("[...document.querySelectorAll('#steps li.done')].map(e => e.value)") == [1, 2, 3]
            assert (await page.js("document.getElementById('pose-middle').textContent")).startswith("+45.0")
            assert "samples" in (await page.js("document.getElementById('imu-state').textContent"))
            assert await page.js("document.getElementById('plot-points').textContent") != "0"
            assert "not table.fault: holds" in (await page.js("document.getElementById('interlocks').textContent"))
            # the read-only viewer sees the same run, and its buttons are off
            await viewer.wait_js("document.getElementById('state').textContent === 'running'", 30, "viewer running")
            assert await viewer.js("document.getElementById('role').textContent") == "view only"
            assert await viewer.js("['pause','resume','abort'].every(b => document.getElementById(b).disabled)")
            assert _post(view, {"action": "pause"}, None)[0] == 403
            assert _post(view, {"action": "pause"}, "not-the-token")[0] == 403
            # Pause: at the end of the current step (step 4), through the runtime's request path
            await page.wait_js("!document.getElementById('pause').disabled", 10, "pause enabled")
            await page.js("document.getElementById('pause').click()")
            await page.wait_js("document.getElementById('state').textContent === 'paused'", 60, "paused")
            assert await viewer.wait_js("document.getElementById('state').textContent === 'paused'", 10)
            run_dir = next(d for d in (tmp_path / "runs").iterdir() if d.is_dir())
            states = [e for e in journal_lines(run_dir) if e["event"] == "state"]
            assert states[-1]["to"] == "paused"
            steps_started = [e["step"] for e in journal_lines(run_dir) if e["event"] == "step_start"]
            assert steps_started == [1, 2, 3, 4]
            await asyncio.sleep(1.5)  # it stays paused: no step starts
            assert [e["step"] for e in journal_lines(run_dir) if e["event"] == "step_start"] == [1, 2, 3, 4]
            assert await page.js("document.getElementById('resume').disabled") is False
            await page.js("document.getElementById('resume').click()")
            await page.wait_js("document.querySelector('#steps li.current')?.value === 5", 30, "step 5 running")
            # Abort asks first; Cancel leaves the run alone
            await page.js("document.getElementById('abort').click()")
            assert await page.js("document.getElementById('abort-confirm').hidden") is False
            await page.js("document.getElementById('abort-no').click()")
            assert await page.js("document.getElementById('abort-confirm').hidden") is True
            assert await page.js("document.getElementById('state').textContent") == "running"
            await page.js("document.getElementById('abort').click()")
            await page.js("document.getElementById('abort-yes').click()")
            await page.wait_js("document.getElementById('state').textContent === 'aborted'", 30, "aborted")
            ended = await page.wait_js("!document.getElementById('ended').hidden && "
                                       "document.getElementById('ended').textContent", 10)
            assert "aborted from the live station page" in ended
            return verdict, run_dir

    try:
        verdict, run_dir = asyncio.run(drive())
        out, err = p.communicate(timeout=120)
        out_lines = out.splitlines()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 1, err  # an aborted run
    end = [e for e in journal_lines(run_dir) if e["event"] == "run_end"][-1]
    assert end["status"] == "aborted" and end["reason"] == "aborted from the live station page"
    fault = [e for e in journal_lines(run_dir) if e["event"] == "fault"][-1]
    assert fault["source"] == "operator"
    assert any(e["event"] == "safe_state" for e in journal_lines(run_dir))
    result = json.loads((run_dir / "result.json").read_text())
    assert result["measurements"][0]["verdict"]["y"] == verdict  # the page's verdict is the report's
    assert any(line.startswith("state: running -> paused") for line in out_lines)


def test_the_control_token_is_needed_and_bad_requests_are_refused(tmp_path):
    p, view, control = _start(tmp_path)
    token = control.split("#token=")[1]
    try:
        with urllib.request.urlopen(view + "api/state", timeout=10) as r:
            state = json.load(r)
        assert state["static"]["procedure"] == "live" and [s["index"] for s in state["static"]["steps"]] == [1, 2, 3, 4, 5, 6]
        with urllib.request.urlopen(view, timeout=10) as r:
            html = r.read().decode()
            assert "Content-Security-Policy" in r.headers and "default-src 'self'" in r.headers["Content-Security-Policy"]
        assert '<script src="console.js"' in html and "http" not in html.split("<body>")[0].replace("http-equiv", "")
        assert _post(view, {"action": "abort"}, None) == (403, {"ok": False, "message": "this viewer has no control token (read-only)"})
        code, body = _post(view, {"action": "explode"}, token)
        assert code in (400, 409)
        deadline = time.monotonic() + 30
        while True:  # once the executor is seen, a good token aborts
            code, body = _post(view, {"action": "abort"}, token)
            if code == 200 or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        assert code == 200 and "safe state" in body["message"]
        p.communicate(timeout=120)
        assert p.returncode == 1
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_serve_spec_and_errors():
    assert parse_spec("8765") == ("127.0.0.1", 8765)
    assert parse_spec(":0") == ("127.0.0.1", 0)
    assert parse_spec("0.0.0.0:80") == ("0.0.0.0", 80)
    assert parse_spec("[::1]:9000") == ("::1", 9000)
    for bad in ("http", "1:2:x", "70000", "[::1]9000"):
        with pytest.raises(ServeSpecError):
            parse_spec(bad)


def test_a_bad_serve_option_is_a_message_and_nothing_runs(tmp_path):
    proc_path = write_procedure(tmp_path, STEPS, name="live", params=PARAMS)
    r = subprocess.run(TILTLAB + ["run", str(proc_path), "--serve", "abc", "--out", "runs"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--serve 'abc': the port must be a number" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "runs").exists()


def test_the_plot_is_the_last_minutes_in_a_bounded_number_of_bucket_means():
    pts = [(t * 0.5, 0.001 * t, -0.002 * t, -1.0) for t in range(4000)]  # 2000 s of points
    d = downsample(pts, window_s=600.0, n=300)
    assert len(d["t"]) == 300 and d["t"][0] >= 2000 - 0.5 - 600 and d["t"][-1] <= 1999.5
    # bucket means: each is the mean of its points, so a linear series stays on its line
    for t, x in zip(d["t"], d["x"]):
        assert x == pytest.approx(0.002 * t, rel=1e-9)
    assert all(z == -1.0 for z in d["z"])
    small = downsample(pts[:10])
    assert small["t"] == [p[0] for p in pts[:10]]


def test_a_port_in_use_is_a_message_and_nothing_runs(tmp_path):
    import socket

    proc_path = write_procedure(tmp_path, STEPS, name="live", params=PARAMS)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run(TILTLAB + ["run", str(proc_path), "--serve", str(port), "--out", "runs"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "is in use" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "runs").exists()


# ---------------------------------------------------------------- the Host header (DNS rebinding)


def _page(tmp_path):
    from tiltlab.engine.app.session import load

    proc, station = load(str(write_procedure(tmp_path, STEPS, name="live", params=PARAMS)))
    return LivePage(proc, station, None)


def _raw(addr: str, port: int, host: str | None, method: str = "GET", path: str = "/api/state",
         extra: str = "", body: bytes = b"") -> tuple[int, bytes]:
    """One HTTP/1.1 request written byte by byte, as a page on another origin gets its browser to send
    it after DNS rebinding: the Host is the attacker's name, the address is this server's."""
    import socket

    head = f"{method} {path} HTTP/1.1\r\n" + (f"Host: {host}\r\n" if host is not None else "")
    head += f"Connection: close\r\nContent-Length: {len(body)}\r\n{extra}\r\n"
    with socket.create_connection((addr, port), timeout=10) as s:
        s.sendall(head.encode("latin-1") + body)
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    status_line, _, rest = data.partition(b"\r\n")
    return int(status_line.split()[1]), rest.partition(b"\r\n\r\n")[2]


@contextlib.contextmanager
def _server(tmp_path, host):
    from tiltlab.engine.app.console_server import ConsoleServer

    page = _page(tmp_path)
    server = ConsoleServer(page, host, 0)
    try:
        server.start()
    except OSError as e:
        page.close()
        pytest.skip(f"cannot bind {host} here: {e}")
    try:
        yield server, page
    finally:
        server.stop()
        page.close()


def test_a_forged_host_is_refused_and_the_bound_address_and_localhost_are_answered(tmp_path):
    with _server(tmp_path, "127.0.0.1") as (server, page):
        port = server.port
        for host in (f"127.0.0.1:{port}", "127.0.0.1", f"localhost:{port}", "localhost", f"LocalHost:{port}"):
            code, body = _raw("127.0.0.1", port, host)
            assert code == 200 and json.loads(body)["static"]["procedure"] == "live", host
        for host in ("evil.example", f"evil.example:{port}", f"127.0.0.1.evil.example:{port}", f"[::1]:{port}",
                     f"127.0.0.1:{port + 1}", f"localhost:{port}x", ""):
            code, body = _raw("127.0.0.1", port, host)
            assert code == 421 and b'"procedure"' not in body, (host, code)
        assert _raw("127.0.0.1", port, None)[0] == 400  # no Host at all: aiohttp's parser refuses it first
        for method, path in (("GET", "/"), ("GET", "/console.js"), ("GET", "/events")):
            assert _raw("127.0.0.1", port, "evil.example", method, path)[0] == 421, path
        # a button pressed from the attacker's page, even with the token, reaches nothing
        code, body = _raw("127.0.0.1", port, f"evil.example:{port}", "POST", "/api/control",
                          f"Authorization: Bearer {page.token}\r\nContent-Type: application/json\r\n",
                          b'{"action": "abort"}')
        assert code == 421 and b"abort" not in body


def test_an_ipv6_loopback_page_answers_its_bracketed_forms_and_localhost(tmp_path):
    with _server(tmp_path, "::1") as (server, _):
        port = server.port
        for host in (f"[::1]:{port}", "[::1]", f"[0:0:0:0:0:0:0:1]:{port}", f"localhost:{port}"):
            assert _raw("::1", port, host)[0] == 200, host
        for host in ("::1", f"127.0.0.1:{port}", f"evil.example:{port}", f"[::2]:{port}"):
            assert _raw("::1", port, host)[0] == 421, host


def test_a_page_bound_to_a_name_or_to_every_interface_answers_its_names_only(tmp_path):
    import socket

    with _server(tmp_path, "localhost") as (server, _):  # the name, and the addresses it was bound to
        port = server.port
        for host in (f"localhost:{port}", f"127.0.0.1:{port}"):
            assert _raw("127.0.0.1", port, host)[0] == 200, host
        assert _raw("127.0.0.1", port, f"evil.example:{port}")[0] == 421
    with _server(tmp_path, "0.0.0.0") as (server, _):  # the address it was reached at, the machine's name
        port = server.port
        for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"{socket.gethostname()}:{port}", f"0.0.0.0:{port}"):
            assert _raw("127.0.0.1", port, host)[0] == 200, host
        for host in (f"evil.example:{port}", f"10.1.2.3:{port}"):
            assert _raw("127.0.0.1", port, host)[0] == 421, host


def test_a_page_other_machines_can_reach_is_warned_about_on_stderr(tmp_path):
    proc_path = write_procedure(tmp_path, "  - start imu\n  - home\n", name="short", params=PARAMS)
    env = {k: v for k, v in os.environ.items() if k != "TILTLAB_DB"}
    env.update(TILTLAB_REPORT_PLOTS="0")

    def served(spec):
        r = subprocess.run(TILTLAB + ["run", str(proc_path), "--serve", spec, "--out", "runs"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=120, env=env)
        assert r.returncode == 0, r.stderr
        return r

    wide = served("0.0.0.0:0")
    assert "warning: the live page is reachable from other machines" in wide.stderr
    assert "the control token travels in clear" in wide.stderr
    for spec in ("0", "localhost:0"):  # loopback only: nothing to warn about
        assert "reachable from other machines" not in served(spec).stderr


# each window lasts 5 s at --pace 4: long enough for the page to be polled in it on a loaded machine
MEASURE_STEPS = ("  - start imu\n"
                 "  - move middle to 45 deg\n"
                 "  - measure: step middle by $step\n    axes: [y]\n    dwell: 20 s\n    repeat: 2\n"
                 "    design: before-after-back\n    label: rung 68 ug\n"
                 "  - home\n")


def _state(view: str) -> dict:
    with urllib.request.urlopen(view + "api/state", timeout=10) as r:
        return json.load(r)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_during_a_measure_the_page_says_which_window_and_plots_micro_g_from_its_reference(tmp_path):
    """Which repeat and which window is being recorded, its seconds left and the rung's label; the plot
    in µg relative to the measurement's before window (it drew raw g, scaled by the slew, so a step of a
    few µg was invisible); and the view-only page's disabled Abort is not red."""
    exe = chromium_or_skip()
    proc_path = write_procedure(tmp_path, MEASURE_STEPS, name="live", params=PARAMS)
    p, view, _control = serve_run(proc_path, tmp_path, pace=4)
    phases = set()

    async def drive():
        async with Browser(exe, str(tmp_path / "profile-viewer"), view) as page:
            text = await page.wait_js("(() => { const e = document.getElementById('recording');"
                                      " return !e.hidden && e.textContent; })()", 60, "a window being recorded")
            assert re.search(r"measurement #1, repeat 1/2 \(rung 68 ug\): before window, \d+\.\d s left", text), text
            # the disabled Abort of a view-only page is grey, not the red of a live button
            bg = await page.js("getComputedStyle(document.getElementById('abort')).backgroundColor")
            r, g, b = (int(v) for v in re.findall(r"\d+", bg)[:3])
            assert await page.js("document.getElementById('abort').disabled")
            assert not (r > g + 40 and r > b + 40), bg
            for phase in ("after", "back"):
                text = await page.wait_js(f"(() => {{ const t = document.getElementById('recording').textContent;"
                                          f" return t.includes('{phase} window') && t; }})()", 60, f"the {phase} window")
                phases.add(phase)
                state = _state(view)
                plot = state["plot"]
                assert plot["unit"] == "µg" and plot["reference"] == "measurement #1's before window mean"
                assert "before window mean" in await page.js("document.getElementById('plot-reference').textContent")
                ys = plot["y"]
                if phase == "after":  # (the back window follows an excursion of 0.2°: thousands of µg)
                    # 20 arcsec at 45°: y steps by −68.6 µg; raw g would be near −0.7 g, i.e. −7e5 µg
                    assert ys and max(abs(v) for v in ys) < 500 and min(ys) < -40, ys[-5:]
            await page.wait_js("document.getElementById('recording').textContent.includes('repeat 2/2')", 60, "repeat 2")

    try:
        asyncio.run(drive())
        p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert phases == {"after", "back"} and p.returncode == 0
