"""Serial IMU frame formats: encoders and bulk parsers that resynchronise after corrupt bytes.

Three formats (byte-by-byte definitions in docs/stations.md, "Hardware drivers"):

- ``ascii``: one NMEA-like line per sample,
  ``$IMU,<seq>,<t>,<ax>,<ay>,<az>,<temp>*<CS>\\r\\n``, where CS is two hex digits of the XOR of every
  byte between ``$`` and ``*`` (both excluded). Accelerations in g, t in seconds of device time,
  temp in degC.
- ``ascii-gyro``: the same line with the talker ``IMG`` and the gyro's rates (rad/s) after the
  accelerations: ``$IMG,<seq>,<t>,<ax>,<ay>,<az>,<gx>,<gy>,<gz>,<temp>*<CS>\\r\\n``.
- ``binary``: a 40-byte KVH-1750-like frame: header FE 81 FF 55, gyro x/y/z and accel x/y/z as
  big-endian float32, status, reserved byte, temperature int16 (0.01 degC), sequence uint32, CRC32
  (zlib polynomial) of bytes 0..35, all big-endian. Device time is sequence / rate.

A parser is fed whatever bytes have arrived and returns every complete, valid frame among them as
numpy arrays. It works on the whole buffer at once (vectorised header search, vectorised checksums),
never byte by byte, because a 921,600 baud line delivers up to ~2,300 binary frames a second and
the scan loop must spend microseconds on them. Bytes that belong to no returned frame are skipped and
counted; frames with a bad checksum, cut off by the next frame (truncated), with a field that breaks
its syntax (ascii: the sequence number is an integer of 1-19 digits, at most 2^63 - 1), with a NaN or
infinite value, or (binary) with an accelerometer marked invalid in the status byte are counted and
never returned; a repeated sequence number is a duplicate (counted, not returned), gaps in the
sequence numbers are counted as dropped frames, and the binary sequence is unwrapped at 2^32 for its
device time. docs/stations.md ("Serial IMU") lists every counter.

XOR-8 (the ascii format) detects every single corrupted byte in a line but misses about one in 256
lines with several corrupted bytes whose changes cancel; the parser also rejects any line whose fields
are not strictly numeric, which catches most of those. On a noisy line use the binary format: CRC32
detects every burst of up to 32 bits and all but 2^-32 of the rest.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass

import numpy as np

FORMATS = ("ascii", "ascii-gyro", "binary")

# ---------------------------------------------------------------------------------------------
# CRC32 (the zlib / IEEE 802.3 polynomial, reflected), table-driven and vectorised over frames.

_CRC_TABLE = np.zeros(256, dtype=np.uint32)
for _i in range(256):
    _c = _i
    for _ in range(8):
        _c = (_c >> 1) ^ 0xEDB88320 if _c & 1 else _c >> 1
    _CRC_TABLE[_i] = _c
del _i, _c


def crc32_rows(rows: np.ndarray) -> np.ndarray:
    """zlib.crc32 of every row of a (n, m) uint8 array, vectorised over rows (m steps of n lanes)."""
    crc = np.full(rows.shape[0], 0xFFFFFFFF, dtype=np.uint32)
    for j in range(rows.shape[1]):
        crc = _CRC_TABLE[(crc ^ rows[:, j]) & 0xFF] ^ (crc >> np.uint32(8))
    return crc ^ np.uint32(0xFFFFFFFF)


# ---------------------------------------------------------------------------------------------
# What a parser returns.


@dataclass
class Frames:
    """Valid frames decoded from one feed, in arrival order."""

    seq: np.ndarray  # int64
    t: np.ndarray  # float64, device time in seconds
    accel: np.ndarray  # (n, 3) float64, g
    temp: np.ndarray  # float64, degC
    gyro: np.ndarray | None = None  # (n, 3) float64, rad/s (binary only)
    status: np.ndarray | None = None  # uint8 (binary only)

    def __len__(self) -> int:
        return int(self.seq.shape[0])

    @classmethod
    def empty(cls, with_gyro: bool = False) -> "Frames":
        return cls(np.empty(0, np.int64), np.empty(0), np.empty((0, 3)), np.empty(0),
                   np.empty((0, 3)) if with_gyro else None, np.empty(0, np.uint8) if with_gyro else None)


@dataclass
class Counters:
    frames: int = 0  # valid frames returned
    bad_checksum: int = 0  # complete frames whose checksum failed
    truncated: int = 0  # frames cut off by the next one (binary: a valid frame starts inside; ascii: no *HH CR LF end)
    malformed: int = 0  # ascii: checksum right but a field is not what its syntax allows
    non_finite: int = 0  # checksum right but a value is NaN or infinite
    accel_invalid: int = 0  # binary: checksum right but the status byte marks an accelerometer invalid
    dropped: int = 0  # frames missing from the sequence (sum of gaps)
    duplicates: int = 0  # a frame with the previous frame's sequence number (not returned)
    skipped_bytes: int = 0  # bytes that belonged to no frame with a right checksum
    restarts: int = 0  # the sequence went backwards (the device restarted)

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass
class _SeqTracker:
    """Gaps, duplicates and restarts of the sequence numbers, and their unwrapped count.

    `modulus` None: the numbers never wrap (ascii, 0 ... 2^63-1); else they wrap at it (binary, 2^32).
    Step d from the previous number (mod modulus): 1 is the next frame, 2... a gap of d-1 dropped
    frames, 0 a duplicate, and a step back (d > modulus/2 + 1, or negative without a modulus) a
    restart. The unwrapped number grows by d across wraps and restarts from the raw one."""

    modulus: int | None = None
    last: int | None = None
    last_ext: int = 0

    def update(self, seq: np.ndarray, counters: Counters) -> tuple[np.ndarray | None, np.ndarray]:
        """Counts seq's steps; returns (rows to keep, None = all; unwrapped numbers of all rows)."""
        M = self.modulus
        if seq.size <= 64:
            # A scan's worth: plain ints beat a dozen numpy calls on a few lanes.
            prev = int(seq[0]) - 1 if self.last is None else self.last
            ext_prev = (int(seq[0]) - 1) if self.last is None else self.last_ext
            off0 = ext_prev - prev  # unwrapped - raw: constant unless the batch wraps or restarts
            keep = None
            ext = []
            same = True
            for i, s in enumerate(seq.tolist()):
                d = s - prev if M is None else (s - prev) % M
                if d == 0:
                    counters.duplicates += 1
                    keep = np.ones(seq.size, bool) if keep is None else keep
                    keep[i] = False
                    e = ext_prev
                elif d < 0 or (M is not None and d > M // 2 + 1):
                    counters.restarts += 1
                    e = s
                else:
                    counters.dropped += d - 1
                    e = ext_prev + d
                ext.append(e)
                same = same and e - s == off0
                prev, ext_prev = s, e
            self.last, self.last_ext = prev, ext_prev
            if M is None or same:
                return keep, (seq if off0 == 0 or M is None else seq + off0)
            return keep, np.array(ext, dtype=np.int64)
        prev = np.empty_like(seq)
        prev[0] = seq[0] - 1 if self.last is None else self.last
        prev[1:] = seq[:-1]
        d = seq - prev if M is None else (seq - prev) % M
        dup = d == 0
        back = d < 0 if M is None else d > M // 2 + 1
        fwd = ~(dup | back)
        counters.duplicates += int(dup.sum())
        counters.restarts += int(back.sum())
        gaps = d[fwd] - 1
        # Python ints when a sum of ascii gaps (each up to 2^63) could overflow int64.
        counters.dropped += int(gaps.sum()) if gaps.size == 0 or gaps.max() < 1 << 40 else sum(gaps.tolist())
        if M is None:  # no wrap: the unwrapped numbers are the numbers
            self.last, self.last_ext = int(seq[-1]), int(seq[-1])
            return (None if not dup.any() else ~dup), seq
        step = np.where(fwd, d, 0)
        base = (int(seq[0]) - 1) if self.last is None else self.last_ext
        ext = base + np.cumsum(step)
        for r in np.flatnonzero(back).tolist():  # rare: each restart starts the count again from the raw number
            ext[r:] += int(seq[r]) - int(ext[r])
        self.last, self.last_ext = int(seq[-1]), int(ext[-1])
        return (None if not dup.any() else ~dup), ext


class _Parser:
    modulus: int | None = None

    def __init__(self) -> None:
        self._buf = b""
        self.counters = Counters()
        self._seq = _SeqTracker(self.modulus)

    @property
    def pending(self) -> int:
        """Bytes held back because they may begin a frame that has not fully arrived."""
        return len(self._buf)

    def feed(self, data: bytes) -> Frames:
        # What is kept between feeds is at most one unfinished frame (< 40 or 165 bytes), so the
        # buffer never grows, however far behind the reader falls.
        buf = self._buf + bytes(data) if self._buf else bytes(data)
        frames, keep_from = self._parse(buf)
        self._buf = buf[keep_from:]
        self.counters.frames += len(frames)
        return frames

    def _parse(self, buf: bytes) -> tuple[Frames, int]:  # pragma: no cover - abstract
        raise NotImplementedError


# ---------------------------------------------------------------------------------------------
# Binary, KVH-1750-like.

BINARY_HEADER = bytes((0xFE, 0x81, 0xFF, 0x55))
BINARY_LENGTH = 40
STATUS_OK = 0x77  # bits 0-2: gyro x/y/z valid; bits 4-6: accel x/y/z valid
ACCEL_VALID = 0x70
_BINARY_BODY = np.dtype([("header", ">u4"), ("gyro", ">f4", (3,)), ("accel", ">f4", (3,)), ("status", "u1"),
                         ("reserved", "u1"), ("temp", ">i2"), ("seq", ">u4")])
_BINARY_FRAME = np.dtype(_BINARY_BODY.descr + [("crc", ">u4")])
assert _BINARY_FRAME.itemsize == BINARY_LENGTH
_BINARY_OFFSETS = np.arange(BINARY_LENGTH)
_VECTOR_CRC_FROM = 256  # candidates; below this zlib.crc32 per candidate is faster


def encode_binary(seq, accel, temp, gyro=None, status=None) -> bytes:
    """Binary frames for n samples (seq (n,), accel (n, 3) g, temp (n,) degC, gyro (n, 3) rad/s)."""
    seq = np.asarray(seq, dtype=np.int64).reshape(-1)
    n = seq.shape[0]
    rec = np.zeros(n, dtype=_BINARY_FRAME)
    rec["header"] = int.from_bytes(BINARY_HEADER, "big")
    rec["gyro"] = np.zeros((n, 3)) if gyro is None else np.asarray(gyro).reshape(n, 3)
    rec["accel"] = np.asarray(accel).reshape(n, 3)
    rec["status"] = STATUS_OK if status is None else status
    rec["temp"] = np.clip(np.round(np.asarray(temp, dtype=float) * 100.0), -32768, 32767)
    rec["seq"] = seq % (1 << 32)
    rows = rec.view(np.uint8).reshape(n, BINARY_LENGTH)
    rec["crc"] = crc32_rows(rows[:, :BINARY_LENGTH - 4])
    return rec.tobytes()


class BinaryParser(_Parser):
    """Parser of the binary format; `rate` (Hz) turns sequence numbers into device time."""

    format = "binary"
    modulus = 1 << 32

    def __init__(self, rate: float) -> None:
        super().__init__()
        self.rate = float(rate)

    def _parse(self, buf: bytes) -> tuple[Frames, int]:
        a = np.frombuffer(buf, dtype=np.uint8)
        n = a.shape[0]
        L = BINARY_LENGTH
        if n < 4:
            keep_from = self._keep_prefix(a, 0)
            self.counters.skipped_bytes += keep_from
            return Frames.empty(True), keep_from
        h = BINARY_HEADER
        cand = np.flatnonzero((a[:-3] == h[0]) & (a[1:-2] == h[1]) & (a[2:-1] == h[2]) & (a[3:] == h[3]))
        complete = cand[cand + L <= n]
        if complete.size:
            rows = a[complete[:, None] + _BINARY_OFFSETS]
            crc = rows[:, L - 4:].copy().view(">u4").reshape(-1)
            if complete.size < _VECTOR_CRC_FROM:
                # A scan's worth of frames: zlib per frame beats 36 vectorised steps over few lanes.
                ok = np.fromiter((zlib.crc32(buf[p:p + L - 4]) for p in complete.tolist()), np.uint32,
                                 complete.size) == crc
            else:
                ok = crc32_rows(rows[:, :L - 4]) == crc
        else:
            rows = np.empty((0, L), np.uint8)
            ok = np.empty(0, bool)
        good = complete[ok]
        if good.size > 1 and np.any(np.diff(good) < L):
            # Two valid frames overlap only in a hostile stream; keep the earlier one.
            keep = np.zeros(good.size, bool)
            end = -1
            for i, p in enumerate(good):
                if p >= end:
                    keep[i] = True
                    end = p + L
            good_idx = np.flatnonzero(ok)[keep]
            good = good[keep]
        else:
            good_idx = np.flatnonzero(ok)
        end_last = int(good[-1]) + L if good.size else 0
        # A failed candidate inside an accepted frame is part of that frame, not a bad checksum.
        bad = complete[~ok]
        if bad.size and good.size:
            j = np.searchsorted(good, bad, side="right") - 1
            inside = (j >= 0) & (bad < good[np.maximum(j, 0)] + L)
            bad = bad[~inside]
            # A failed one with a valid frame starting inside its 40 bytes was cut off by it.
            k = np.searchsorted(good, bad, side="right")
            cut = (k < good.size) & (good[np.minimum(k, good.size - 1)] < bad + L)
            self.counters.truncated += int(cut.sum())
            bad = bad[~cut]
        self.counters.bad_checksum += int(bad.size)
        # Keep from the first candidate after the last frame that has not fully arrived.
        tail = cand[(cand >= end_last) & (cand + L > n)]
        keep_from = int(tail[0]) if tail.size else self._keep_prefix(a, end_last)
        if good.size == 0:
            self.counters.skipped_bytes += keep_from
            return Frames.empty(True), keep_from
        rec = rows[good_idx].copy().view(_BINARY_FRAME).reshape(-1)
        accel = rec["accel"].astype(np.float64)
        gyro = rec["gyro"].astype(np.float64)
        # The checksum is right, but the device says an accelerometer is invalid, or a value is not
        # a number: neither is a sample. (The gyro bits are not checked: the engine uses no gyro.)
        status_ok = (rec["status"] & ACCEL_VALID) == ACCEL_VALID
        finite = np.isfinite(accel).all(axis=1) & np.isfinite(gyro).all(axis=1)
        if not (status_ok.all() and finite.all()):
            self.counters.accel_invalid += int((~status_ok).sum())
            self.counters.non_finite += int((status_ok & ~finite).sum())
            use = status_ok & finite
            rec, accel, gyro = rec[use], accel[use], gyro[use]
        if rec.size == 0:
            self.counters.skipped_bytes += keep_from
            return Frames.empty(True), keep_from
        seq = rec["seq"].astype(np.int64)
        keep, ext = self._seq.update(seq, self.counters)
        # Device time from the unwrapped count: a wrap at 2^32 inside one read stays a step of 1/rate.
        t = ext / self.rate
        if keep is not None:
            rec, accel, gyro, seq, t = rec[keep], accel[keep], gyro[keep], seq[keep], t[keep]
        # Every byte is in a returned frame, or skipped (garbage, and every rejected frame), or kept.
        self.counters.skipped_bytes += keep_from - L * int(seq.size)
        return Frames(seq=seq, t=t, accel=accel, temp=rec["temp"].astype(np.float64) / 100.0, gyro=gyro,
                      status=rec["status"].copy()), keep_from

    @staticmethod
    def _keep_prefix(a: np.ndarray, start: int) -> int:
        """Where the unfinished header at the end of the buffer begins (1-3 bytes), else len(a)."""
        n = a.shape[0]
        for k in (3, 2, 1):
            if n - k >= start and bytes(a[n - k:]) == BINARY_HEADER[:k]:
                return n - k
        return n


# ---------------------------------------------------------------------------------------------
# ASCII, NMEA-like.

ASCII_TALKER = b"IMU"
ASCII_MAX_LINE = 160  # bytes from '$' to '\n'; a longer "line" is garbage
ASCII_GYRO_TALKER = b"IMG"  # the variant with the gyro's fields: another talker, so a line says which it is
_TALKER_OFFSETS = np.arange(1, len(ASCII_TALKER) + 2)  # both talkers are 3 letters
_DOLLAR, _STAR, _CR, _LF, _COMMA = 0x24, 0x2A, 0x0D, 0x0A, 0x2C
_HEX = np.full(256, -1, dtype=np.int16)
for _k, _ch in enumerate(b"0123456789ABCDEF"):
    _HEX[_ch] = _k
for _k, _ch in enumerate(b"abcdef"):
    _HEX[_ch] = 10 + _k
del _k, _ch
# Syntax weights: a comma counts 1, a character that is not part of a number 1024, so that one prefix
# sum tells per line both "exactly five commas" and "nothing else but numbers" (lines are < 1024 bytes).
_WEIGHT = np.full(256, 1024, dtype=np.int32)
_WEIGHT[list(b"0123456789+-.eE")] = 0
_WEIGHT[_COMMA] = 1


def _xor_checksum(payload: bytes) -> int:
    return int(np.bitwise_xor.reduce(np.frombuffer(payload, np.uint8))) if payload else 0


def encode_ascii(seq, t, accel, temp, gyro=None) -> bytes:
    """ASCII lines for n samples. Accelerations get 9 decimals (1 ng), t 6 (1 us), temp 2; with `gyro`
    ((n, 3) rad/s) the `$IMG` variant, its rates with 9 decimals (1 nrad/s, 2e-4 deg/h)."""
    seq = np.asarray(seq, dtype=np.int64).reshape(-1)
    t = np.asarray(t, dtype=float).reshape(-1)
    accel = np.asarray(accel, dtype=float).reshape(-1, 3)
    temp = np.asarray(temp, dtype=float).reshape(-1)
    out = []
    if gyro is None:
        for i in range(seq.shape[0]):
            body = b"IMU,%d,%.6f,%.9f,%.9f,%.9f,%.2f" % (seq[i], t[i], accel[i, 0], accel[i, 1], accel[i, 2], temp[i])
            out.append(b"$%s*%02X\r\n" % (body, _xor_checksum(body)))
        return b"".join(out)
    gyro = np.asarray(gyro, dtype=float).reshape(-1, 3)
    for i in range(seq.shape[0]):
        body = b"IMG,%d,%.6f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.2f" % (
            seq[i], t[i], accel[i, 0], accel[i, 1], accel[i, 2], gyro[i, 0], gyro[i, 1], gyro[i, 2], temp[i])
        out.append(b"$%s*%02X\r\n" % (body, _xor_checksum(body)))
    return b"".join(out)


# One clean line, strictly: the talker, an unsigned integer, five fields of number characters, two hex
# digits, CR LF. Every match is a line the general path would also frame and check (no '$' or '*'
# can occur inside it).


def _clean_line(talker: bytes, fields: int) -> re.Pattern:
    return re.compile(rb"\$" + talker + rb",(([0-9]{1,19}),[0-9+\-.eE]*(?:,[0-9+\-.eE]*){%d})\*([0-9A-Fa-f]{2})\r\n"
                      % (fields - 2))


SEQ_MAX = (1 << 63) - 1  # ascii sequence numbers: 1 to 19 decimal digits, 0 ... 2^63 - 1
_SEQ_MAX_TEXT = b"%d" % SEQ_MAX
_DIGIT = np.zeros(256, dtype=np.int8)
_DIGIT[list(b"0123456789")] = 1
_SEQ_OFFSETS = np.arange(21)  # up to 19 digits, the comma after them, one more
_EXACT = float(1 << 53)  # below this a parsed float64 is the integer itself


def _seq_values(texts: list[bytes]) -> np.ndarray | None:
    """The sequence fields (1-19 digits each) as int64, or None if one is above 2^63 - 1."""
    if max(map(len, texts)) == 19 and any(len(x) == 19 and x > _SEQ_MAX_TEXT for x in texts):
        return None
    return np.array(texts).astype(np.int64)


class AsciiParser(_Parser):
    format = "ascii"
    fast = True  # tests switch it off to hold the fast path to the general one
    talker = ASCII_TALKER
    fields = 6  # seq, t, ax, ay, az, temp
    _talker = np.frombuffer(ASCII_TALKER + b",", np.uint8)
    _clean = _clean_line(ASCII_TALKER, 6)
    _talker_xor = _xor_checksum(ASCII_TALKER + b",") ^ _COMMA  # the talker, and the comma _fast appends

    def _empty(self) -> Frames:
        return Frames.empty()

    def _parse(self, buf: bytes) -> tuple[Frames, int]:
        if self.fast:
            done = self._parse_clean(buf)
            if done is not None:
                return done
        return self._parse_general(buf)

    def _parse_clean(self, buf: bytes) -> tuple[Frames, int] | None:
        """The common case, a clean stream, in a handful of C-level calls (a scan's ~13 lines cost
        ~50 numpy calls on the general path, whose fixed cost per call dominates at that size).
        Returns None, having changed nothing, unless the buffer is nothing but valid lines and at
        most the beginning of one more; the general path then decides and counts."""
        tail_start = buf.rfind(b"\n") + 1
        tail = buf[tail_start:]
        if tail:
            # What the general path would keep waiting for: one '$' that began a line, no checksum
            # complete yet (the '*' is followed by at most 4 bytes), not longer than a line.
            star = tail.find(b"*")
            if (tail[0] != _DOLLAR or tail.count(b"$") != 1 or len(tail) > ASCII_MAX_LINE + 5
                    or (star >= 0 and len(tail) - star > 4)):
                return None
        if tail_start == 0:
            return self._empty(), 0
        lines = self._clean.findall(buf, 0, tail_start)
        m = len(lines)
        if m == 0:
            return None
        bodies = [b for b, _, _ in lines]
        # The matches do not overlap and lie inside buf[:tail_start]; if their lengths add up to it,
        # they cover it all: no garbage anywhere. ("$IMU," and "*HH\r\n" are 5 bytes each.)
        if sum(map(len, bodies)) + 10 * m != tail_start or max(map(len, bodies)) > ASCII_MAX_LINE - 5:
            return None
        joined = b",".join(bodies) + b","
        lens = np.fromiter(map(len, bodies), np.int64, m) + 1
        xor = np.bitwise_xor.reduceat(np.frombuffer(joined, np.uint8), np.cumsum(lens) - lens) ^ self._talker_xor
        sent = np.frombuffer(bytes.fromhex(b"".join(c for _, _, c in lines).decode()), np.uint8)
        if not np.array_equal(xor, sent):
            return None
        try:
            values = np.fromstring(joined[:-1], sep=",")  # C parser; strict: raises on a bad token
        except ValueError:
            return None
        if values.size != self.fields * m:
            return None
        values = values.reshape(m, self.fields)
        if not np.isfinite(values[:, 1:]).all():
            return None
        if values[:, 0].max() < _EXACT:  # every sequence number exact as parsed
            seq = values[:, 0].astype(np.int64)
        else:
            seq = _seq_values([q for _, q, _ in lines])
            if seq is None:
                return None
        frames, keep = self._frames(seq, values[:, 1:])
        if keep is not None:  # a duplicate's bytes are skipped, as on the general path
            self.counters.skipped_bytes += int((lens[~keep] + 9).sum())
        return frames, tail_start

    def _frames(self, seq: np.ndarray, values: np.ndarray) -> tuple[Frames, np.ndarray | None]:
        """Frames from the sequence numbers and the (n, fields - 1) other fields, duplicates left out; and
        which rows were kept (None: all)."""
        keep, _ = self._seq.update(seq, self.counters)
        if keep is not None:
            seq, values = seq[keep], values[keep]
        return Frames(seq=seq, t=values[:, 0].copy(), accel=values[:, 1:4].copy(), temp=values[:, 4].copy()), keep

    def _parse_general(self, buf: bytes) -> tuple[Frames, int]:
        a = np.frombuffer(buf, dtype=np.uint8)
        n = a.shape[0]
        dollars = np.flatnonzero(a == _DOLLAR)
        if dollars.size == 0:
            self.counters.skipped_bytes += n
            return self._empty(), n
        stars = np.append(np.flatnonzero(a == _STAR), n)  # n: "no '*' yet"
        # For each '$': the next '*' and the next '$'. A line is "$ ... * h h \r \n" with no '$'
        # inside; a '$' followed by another '$' before its '*' began a line that was cut off.
        js = np.searchsorted(stars, dollars, side="right")
        star = stars[np.minimum(js, stars.size - 1)]
        next_dollar = np.append(dollars[1:], n)
        complete = (star + 4 < n) & (star < next_dollar) & (star - dollars <= ASCII_MAX_LINE)
        s, e = dollars[complete], star[complete]
        # complete ⇒ e + 4 < n, so these gathers (and the talker's in _decode) stay in the buffer.
        framed = (a[e + 3] == _CR) & (a[e + 4] == _LF)
        hi, lo = _HEX[a[e + 1]], _HEX[a[e + 2]]
        framed &= (hi >= 0) & (lo >= 0)
        s, e, hi, lo = s[framed], e[framed], hi[framed], lo[framed]
        prefix = np.bitwise_xor.accumulate(a)
        xor = prefix[e - 1] ^ prefix[s]  # XOR of a[s+1 : e]
        ok = xor == (hi * 16 + lo)
        self.counters.bad_checksum += int((~ok).sum())
        s, e = s[ok], e[ok]
        # Where to keep from: the first '$' after the last framed line that may still be arriving.
        end_last = int(e[-1]) + 5 if e.size else 0
        # Only the last '$' can begin a line that is still arriving (any earlier one is followed by
        # another '$' before its end, so that line was cut off).
        last = int(dollars[-1])
        waiting = not complete[-1] and last >= end_last and n - last <= ASCII_MAX_LINE + 5
        keep_from = last if waiting else n
        # Every other '$' that did not begin a line ending in "*HH\r\n" began one that was cut off.
        self.counters.truncated += int(dollars.size - framed.size + (~framed).sum()) - int(waiting)
        frames, good_bytes = self._decode(buf, a, s, e)
        self.counters.skipped_bytes += keep_from - good_bytes
        return frames, keep_from

    def _decode(self, buf: bytes, a: np.ndarray, s: np.ndarray, e: np.ndarray) -> tuple[Frames, int]:
        if s.size == 0:
            return self._empty(), 0
        # Strict syntax, vectorised: the talker, then only numeric characters and exactly 5 commas,
        # and the first field (the sequence number) 1 to 19 digits.
        talker_ok = (a[s[:, None] + _TALKER_OFFSETS] == self._talker).all(axis=1)
        body_start = s + 1 + len(self.talker) + 1
        talker_ok &= body_start < e
        csum = np.zeros(a.shape[0] + 1, np.int64)
        np.cumsum(_WEIGHT[a], out=csum[1:])
        syntax_ok = talker_ok & ((csum[e] - csum[np.minimum(body_start, e)]) == self.fields - 1)
        # The sequence field: its first 21 bytes at most, gathered per line (not a pass over the buffer).
        head = a[np.minimum(body_start[:, None] + _SEQ_OFFSETS, a.shape[0] - 1)]
        leading_digits = np.cumprod(_DIGIT[head], axis=1).sum(axis=1)
        seq_len = np.minimum(leading_digits, 20)
        ends_in_comma = head[np.arange(head.shape[0]), np.minimum(seq_len, 20)] == _COMMA
        syntax_ok &= (seq_len >= 1) & (seq_len <= 19) & ends_in_comma
        idx = np.flatnonzero(syntax_ok)
        values = np.empty((0, self.fields))
        if idx.size:
            joined = b",".join(buf[b:x] for b, x in zip(body_start[idx].tolist(), e[idx].tolist()))
            try:
                values = np.fromstring(joined, sep=",")  # C parser; strict: raises on a bad token
            except ValueError:
                values = None
            if values is None or values.size != self.fields * idx.size:
                values, idx = self._decode_slowly(buf, body_start, e, idx)
            else:
                values = values.reshape(-1, self.fields)
        # Sequence numbers below 2^53 are exact as parsed; the others again from their digits.
        exact = values[:, 0] < _EXACT
        seq = np.where(exact, values[:, 0], 0.0).astype(np.int64)
        big = np.flatnonzero(~exact)
        if big.size:
            ok = np.ones(idx.size, bool)
            for j in big.tolist():
                v = int(buf[body_start[idx[j]]:body_start[idx[j]] + seq_len[idx[j]]])
                if v <= SEQ_MAX:
                    seq[j] = v
                else:
                    ok[j] = False
            idx, seq, values = idx[ok], seq[ok], values[ok]
        self.counters.malformed += int(s.size - idx.size)
        finite = np.isfinite(values[:, 1:]).all(axis=1)
        self.counters.non_finite += int((~finite).sum())
        idx, seq, values = idx[finite], seq[finite], values[finite, 1:]
        if idx.size == 0:
            return self._empty(), 0
        frames, keep = self._frames(seq, values)
        lens = e[idx] + 5 - s[idx]
        return frames, int(lens.sum() if keep is None else lens[keep].sum())  # bytes of returned lines

    def _decode_slowly(self, buf, body_start, e, idx):
        """One bad token spoilt the bulk parse: parse line by line and drop the lines that fail."""
        rows, keep = [], []
        for i in idx.tolist():
            try:
                row = [float(x) for x in buf[body_start[i]:e[i]].split(b",")]
            except ValueError:
                continue
            if len(row) == self.fields:
                rows.append(row)
                keep.append(i)
        return (np.array(rows, dtype=float).reshape(-1, self.fields), np.array(keep, dtype=np.int64))


class AsciiGyroParser(AsciiParser):
    """The `$IMG` variant: seq, t, ax, ay, az, gx, gy, gz (rad/s), temp."""

    format = "ascii-gyro"
    talker = ASCII_GYRO_TALKER
    fields = 9
    _talker = np.frombuffer(ASCII_GYRO_TALKER + b",", np.uint8)
    _clean = _clean_line(ASCII_GYRO_TALKER, 9)
    _talker_xor = _xor_checksum(ASCII_GYRO_TALKER + b",") ^ _COMMA

    def _empty(self) -> Frames:
        return Frames(np.empty(0, np.int64), np.empty(0), np.empty((0, 3)), np.empty(0), np.empty((0, 3)))

    def _frames(self, seq: np.ndarray, values: np.ndarray) -> tuple[Frames, np.ndarray | None]:
        keep, _ = self._seq.update(seq, self.counters)
        if keep is not None:
            seq, values = seq[keep], values[keep]
        return Frames(seq=seq, t=values[:, 0].copy(), accel=values[:, 1:4].copy(), temp=values[:, 7].copy(),
                      gyro=values[:, 4:7].copy()), keep


def make_parser(fmt: str, rate: float) -> _Parser:
    if fmt == "ascii":
        return AsciiParser()
    if fmt == "ascii-gyro":
        return AsciiGyroParser()
    if fmt == "binary":
        return BinaryParser(rate)
    raise ValueError(f"unknown IMU frame format {fmt!r}; one of {', '.join(FORMATS)}")


def encode(fmt: str, seq, t, accel, temp, gyro=None) -> bytes:
    if fmt == "ascii":
        return encode_ascii(seq, t, accel, temp)
    if fmt == "ascii-gyro":
        return encode_ascii(seq, t, accel, temp, np.zeros((len(np.atleast_1d(seq)), 3)) if gyro is None else gyro)
    if fmt == "binary":
        return encode_binary(seq, accel, temp, gyro)
    raise ValueError(f"unknown IMU frame format {fmt!r}; one of {', '.join(FORMATS)}")
