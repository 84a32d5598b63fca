"""How an ACUTROL reply travels: every message gets one reply.

`prefixed` (the default; what the open TCP drivers read): an 8-byte prefix, a 32-bit status code and
the 32-bit length of the text that follows, then the text: the answers of the message's queries
joined by ';', or `OK` for a message without one. The byte order is a station setting
(`framing: prefixed-le | prefixed-be`) because the manuals do not give it: a lab whose transcript
shows the other order changes one word. `line` is a reply as a text line (LF-terminated) with the
status code in front (`0 OK`), for a serial link whose controller answers that way.
"""

from __future__ import annotations

import struct

FRAMINGS = ("prefixed-le", "prefixed-be", "line")
MAX_TEXT = 32768  # characters of one reply (the manual's buffer size); a longer length is a framing error


class FramingError(Exception):
    """Bytes that are not a reply in the framing the station names."""


def encode(code: int, text: str, framing: str) -> bytes:
    body = text.encode("ascii", "replace")
    if framing == "line":
        return f"{code} {text}".encode("ascii", "replace") + b"\n"
    order = "<" if framing == "prefixed-le" else ">"
    return struct.pack(order + "iI", code, len(body)) + body


def decode(buf: bytes, framing: str) -> tuple[tuple[int, str] | None, bytes]:
    """(the first whole reply in buf or None, the bytes after it)."""
    if framing == "line":
        if b"\n" not in buf:
            return None, buf
        line, rest = buf.split(b"\n", 1)
        head, _, text = line.rstrip(b"\r").decode("ascii", "replace").partition(" ")
        try:
            return (int(head), text), rest
        except ValueError:
            raise FramingError(f"reply line {line[:60]!r} does not start with a status code") from None
    if len(buf) < 8:
        return None, buf
    order = "<" if framing == "prefixed-le" else ">"
    code, n = struct.unpack(order + "iI", buf[:8])
    if n > MAX_TEXT:
        raise FramingError(f"reply prefix {buf[:8].hex()} gives a text of {n} bytes (at most {MAX_TEXT}); "
                           f"is the byte order right (framing: {framing})?")
    if len(buf) < 8 + n:
        return None, buf
    return (code, buf[8:8 + n].decode("ascii", "replace")), buf[8 + n:]
