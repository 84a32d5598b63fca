"""A Language Server Protocol client for the tests: `tiltlab lsp` as a subprocess, JSON-RPC over its
stdin/stdout with Content-Length framing, as an editor speaks it."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def uri(path: Path | str) -> str:
    return Path(path).resolve().as_uri()


class Client:
    def __init__(self, cwd: Path = ROOT):
        self.proc = subprocess.Popen([sys.executable, "-m", "tiltlab.engine.cli.entry", "lsp"], cwd=cwd,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.next_id = 0
        self.responses: dict[int, dict] = {}
        self.notes: queue.Queue = queue.Queue()
        self.lock = threading.Condition()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    # ---------------------------------------------------------------- framing
    def _send(self, message: dict) -> None:
        body = json.dumps(message).encode("utf-8")
        self.proc.stdin.write(b"Content-Length: %d\r\n\r\n" % len(body) + body)
        self.proc.stdin.flush()

    def _read(self) -> None:
        out = self.proc.stdout
        while True:
            length = None
            while True:
                line = out.readline()
                if not line:
                    return
                line = line.strip()
                if not line:
                    break
                name, _, value = line.partition(b":")
                if name.lower() == b"content-length":
                    length = int(value)
            message = json.loads(out.read(length))
            if "id" in message and "method" not in message:
                with self.lock:
                    self.responses[message["id"]] = message
                    self.lock.notify_all()
            elif "id" in message:  # a request of the server's (workDoneProgress, configuration): no
                self._send({"jsonrpc": "2.0", "id": message["id"], "result": None})
            else:
                self.notes.put((time.monotonic(), message))

    # ---------------------------------------------------------------- requests
    def request(self, method: str, params, timeout_s: float = 60.0):
        self.next_id += 1
        rid = self.next_id
        self._send({"jsonrpc": "2.0", "id": rid, "method": method, "params": params})
        deadline = time.monotonic() + timeout_s
        with self.lock:
            while rid not in self.responses:
                if self.proc.poll() is not None:  # it ended: say why, not a timeout
                    raise RuntimeError(f"the server ended (status {self.proc.returncode}) before answering "
                                       f"{method}: {self.proc.stderr.read().decode(errors='replace')[-2000:]}")
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no answer to {method} in {timeout_s} s")
                self.lock.wait(0.1)
            answer = self.responses.pop(rid)
        if "error" in answer:
            raise RuntimeError(f"{method}: {answer['error']}")
        return answer.get("result")

    def notify(self, method: str, params) -> None:
        self._send({"jsonrpc": "2.0", "method": method, "params": params})

    def diagnostics(self, doc_uri: str, timeout_s: float = 60.0, others: dict | None = None):
        """The next publishDiagnostics for `doc_uri`: (when it arrived, its diagnostics). Those for other
        files that come before it are put in `others` (uri -> diagnostics)."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no diagnostics for {doc_uri} in {timeout_s} s")
            try:
                t, message = self.notes.get(timeout=left)
            except queue.Empty:
                continue
            if message.get("method") != "textDocument/publishDiagnostics":
                continue
            params = message["params"]
            if params["uri"] == doc_uri:
                return t, params["diagnostics"]
            if others is not None:
                others[params["uri"]] = params["diagnostics"]

    # ---------------------------------------------------------------- the session
    def initialize(self, root: Path = ROOT) -> dict:
        result = self.request("initialize", {"processId": None, "rootUri": uri(root), "capabilities": {}})
        self.notify("initialized", {})
        return result

    def open(self, path: Path, text: str | None = None, version: int = 1) -> str:
        if text is None:
            text = Path(path).read_bytes().decode("utf-8-sig", errors="replace")  # as an editor shows it
        doc = uri(path)
        self.notify("textDocument/didOpen", {"textDocument": {"uri": doc, "languageId": "yaml", "version": version,
                                                              "text": text}})
        return doc

    def change(self, doc: str, text: str, version: int) -> None:
        self.notify("textDocument/didChange", {"textDocument": {"uri": doc, "version": version},
                                               "contentChanges": [{"text": text}]})

    def close(self) -> int:
        """shutdown, exit: the server's exit status."""
        try:
            self.request("shutdown", None, timeout_s=30)
            self.notify("exit", None)
            return self.proc.wait(timeout=30)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
                f.close()
