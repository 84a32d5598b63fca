"""A headless Chromium driven through the DevTools protocol (its websocket, with aiohttp's client):
enough to load a page, read its DOM and click its buttons, as a person would."""

from __future__ import annotations

import asyncio
import json
import os
import re
import shutil
import subprocess
import time
import urllib.request

import pytest


def chromium_or_skip() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed, and CI requires this test (.ci/run installs it)")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return exe


class Browser:
    """`async with Browser(exe, profile_dir, url) as page:` then `await page.js("…")`."""

    def __init__(self, exe: str, profile: str, url: str):
        self.cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                    "--no-first-run", "--disable-component-update", "--disable-sync", "--disable-quic",
                    f"--user-data-dir={profile}", "--remote-debugging-port=0", "--window-size=1200,1000", url]
        self.proc = None
        self.ws = None
        self.session = None
        self._id = 0

    async def __aenter__(self):
        import aiohttp

        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        port = None
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and port is None:
            line = await asyncio.to_thread(self.proc.stderr.readline)
            m = re.search(r"DevTools listening on ws://127\.0\.0\.1:(\d+)/", line)
            if m:
                port = int(m.group(1))
            elif not line and self.proc.poll() is not None:
                break
        assert port is not None, "chromium did not open its DevTools port"
        asyncio.get_running_loop().run_in_executor(None, self.proc.stderr.read)  # keep the pipe drained
        target = None
        while time.monotonic() < t_end and target is None:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
                pages = [t for t in json.load(r) if t.get("type") == "page"]
            target = pages[0] if pages else None
            if target is None:
                await asyncio.sleep(0.1)
        self.session = aiohttp.ClientSession()
        self.ws = await self.session.ws_connect(target["webSocketDebuggerUrl"], max_msg_size=0)
        await self.call("Runtime.enable")
        return self

    async def __aexit__(self, *exc):
        if self.ws is not None:
            await self.ws.close()
        if self.session is not None:
            await self.session.close()
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait(30)

    async def call(self, method: str, **params) -> dict:
        self._id += 1
        my = self._id
        await self.ws.send_str(json.dumps({"id": my, "method": method, "params": params}))
        while True:
            msg = await asyncio.wait_for(self.ws.receive(), 30)
            data = json.loads(msg.data)
            if data.get("id") == my:
                if "error" in data:
                    raise AssertionError(f"{method}: {data['error']}")
                return data.get("result", {})

    async def js(self, expression: str):
        """The value of a JavaScript expression in the page (JSON-serialisable)."""
        r = await self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise AssertionError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    async def wait_js(self, expression: str, timeout: float = 30.0, what: str | None = None):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            try:
                v = await self.js(expression)
            except AssertionError:
                v = None
            if v:
                return v
            await asyncio.sleep(0.1)
        raise AssertionError(f"timed out waiting for {what or expression}")
