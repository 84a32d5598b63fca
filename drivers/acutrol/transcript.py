"""Transcripts: a session's messages and replies in a file, and a controller that replays one.

A transcript is JSON lines: a header `{"transcript": "acutrol", "dialect": ..., "framing": ...}`
then one `{"message": ..., "code": ..., "reply": ...}` per exchange, in order. `Recorder` writes one
(station key `table.transcript`); `ReplayServer` serves one on loopback as a controller would, in the
recorded framing, and refuses, loudly, a message that is not the next one recorded: a driver change
that alters what is sent fails a test built on a real controller's transcript.
"""

from __future__ import annotations

import json
import socket
import threading
from pathlib import Path

from tiltlab.drivers.acutrol import framing as fr


class Recorder:
    def __init__(self, path: str, dialect: str, framing: str):
        self._f = open(path, "w", encoding="ascii")
        self._f.write(json.dumps({"transcript": "acutrol", "dialect": dialect, "framing": framing}) + "\n")

    def add(self, message: str, code: int, reply: str) -> None:
        self._f.write(json.dumps({"message": message, "code": code, "reply": reply}) + "\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()


class TranscriptError(ValueError):
    pass


def load(path: str | Path) -> tuple[dict, list[dict]]:
    lines = Path(path).read_text(encoding="ascii").splitlines()
    try:
        head = json.loads(lines[0]) if lines else {}
        rows = [json.loads(x) for x in lines[1:] if x.strip()]
    except json.JSONDecodeError as e:
        raise TranscriptError(f"{path}:{e.lineno}: not a transcript line: {e.msg}") from None
    if head.get("transcript") != "acutrol" or head.get("framing") not in fr.FRAMINGS:
        raise TranscriptError(f"{path}:1: not an acutrol transcript header")
    for i, r in enumerate(rows, 2):
        if not (isinstance(r.get("message"), str) and isinstance(r.get("code"), int) and isinstance(r.get("reply"), str)):
            raise TranscriptError(f"{path}:{i}: an exchange needs message (text), code (integer), reply (text)")
    return head, rows


class ReplayServer:
    """Serves a transcript on 127.0.0.1: each message must be the next recorded one."""

    def __init__(self, path: str | Path, host: str = "127.0.0.1", port: int = 0):
        self.head, self.rows = load(path)
        self.framing = self.head["framing"]
        self.next = 0
        self.mismatch: str | None = None
        self._sock = socket.create_server((host, port))
        self.url = f"socket://{host}:{self._sock.getsockname()[1]}"
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self._sock.accept()
            except OSError:
                return
            threading.Thread(target=self._conn, args=(conn,), daemon=True).start()

    def _conn(self, conn: socket.socket) -> None:
        buf = b""
        with conn:
            while True:
                try:
                    data = conn.recv(4096)
                except OSError:
                    return
                if not data:
                    return
                buf += data
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    msg = line.decode("ascii", "replace").rstrip("\r")
                    if self.next >= len(self.rows):
                        self.mismatch = f"message {msg!r} after the transcript's end"
                        return
                    row = self.rows[self.next]
                    if msg != row["message"]:
                        self.mismatch = f"exchange {self.next + 1}: sent {msg!r}, recorded {row['message']!r}"
                        return  # the connection closes: the driver sees a dead link, the test the mismatch
                    self.next += 1
                    conn.sendall(fr.encode(row["code"], row["reply"], self.framing))

    @property
    def done(self) -> bool:
        return self.next == len(self.rows) and self.mismatch is None

    def close(self) -> None:
        self._sock.close()
