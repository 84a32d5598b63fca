"""The serial IMU frame formats: round trips, resynchronisation, and no bad frame ever reaching the data."""

import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from tiltlab.drivers import imu_frames as fr

SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def samples(n, seed=0):
    rng = np.random.default_rng(seed)
    seq = np.arange(n)
    accel = rng.normal(0, 0.7, (n, 3))
    temp = 25 + rng.normal(0, 1, n)
    gyro = rng.normal(0, 0.01, (n, 3))
    return seq, seq / 200.0, accel, temp, gyro


def feed_in_chunks(parser, data, cuts):
    cuts = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    out = [parser.feed(data[a:b]) for a, b in zip(cuts, cuts[1:])]
    seq = np.concatenate([f.seq for f in out]) if out else np.empty(0, np.int64)
    accel = np.concatenate([f.accel for f in out]) if out else np.empty((0, 3))
    temp = np.concatenate([f.temp for f in out]) if out else np.empty(0)
    return seq, accel, temp


def test_binary_frame_is_40_bytes_with_the_kvh_header_and_a_zlib_crc():
    seq, _, accel, temp, gyro = samples(3)
    data = fr.encode_binary(seq, accel, temp, gyro)
    assert len(data) == 3 * 40
    frame = data[40:80]
    assert frame[:4] == bytes.fromhex("FE81FF55")
    assert int.from_bytes(frame[36:40], "big") == zlib.crc32(frame[:36])
    assert int.from_bytes(frame[32:36], "big") == 1
    assert frame[28] == fr.STATUS_OK


def test_vectorised_crc_equals_zlib():
    rows = np.random.default_rng(1).integers(0, 256, (50, 36), dtype=np.uint8)
    assert list(fr.crc32_rows(rows)) == [zlib.crc32(r.tobytes()) for r in rows]


def test_ascii_line_checksum_is_the_xor_between_dollar_and_star():
    line = fr.encode_ascii([7], [0.035], [[0.0, 0.5, -1.0]], [24.5])
    assert line.startswith(b"$IMU,7,0.035000,0.000000000,0.500000000,-1.000000000,24.50*")
    assert line.endswith(b"\r\n")
    body, cs = line[1:].split(b"*")
    x = 0
    for b in body:
        x ^= b
    assert cs[:2] == b"%02X" % x


@SETTINGS
@given(n=st.integers(0, 40), cuts=st.lists(st.integers(0, 4000), max_size=12), fmt=st.sampled_from(fr.FORMATS))
def test_round_trip_in_any_chunking(n, cuts, fmt):
    seq, t, accel, temp, gyro = samples(n)
    parser = fr.make_parser(fmt, 200.0)
    got_seq, got_accel, got_temp = feed_in_chunks(parser, fr.encode(fmt, seq, t, accel, temp, gyro), cuts)
    assert list(got_seq) == list(seq)
    tol = 1e-7 if fmt == "binary" else 1e-9  # float32 against 9 decimals
    np.testing.assert_allclose(got_accel, accel, atol=tol * 8)
    np.testing.assert_allclose(got_temp, temp, atol=0.006)
    assert parser.counters.as_dict() == dict(frames=n, bad_checksum=0, truncated=0, malformed=0, non_finite=0, accel_invalid=0,
                                             dropped=0, duplicates=0, skipped_bytes=0, restarts=0)
    assert parser.pending == 0


@SETTINGS
@given(data=st.binary(max_size=3000), cuts=st.lists(st.integers(0, 3000), max_size=8), fmt=st.sampled_from(fr.FORMATS))
def test_random_bytes_never_crash_and_every_byte_is_accounted_for(data, cuts, fmt):
    parser = fr.make_parser(fmt, 200.0)
    feed_in_chunks(parser, data, cuts)
    c = parser.counters
    if fmt == "binary":
        assert c.frames * fr.BINARY_LENGTH + c.skipped_bytes + parser.pending == len(data)
    else:
        assert c.skipped_bytes + parser.pending <= len(data)
    assert c.frames == 0 or fmt == "ascii"  # a random CRC32 match is a 2^-32 event


def corrupt(data: bytes, edits):
    """Apply (position, kind, byte) edits from the end backwards; return the new bytes and the
    set of original byte positions that were touched."""
    buf = bytearray(data)
    touched = set()
    if not buf:
        return data, touched
    # Positions are in the original's coordinates; editing from the end keeps them valid.
    # One edit per position, so that a deletion does not move a later edit onto the next frame.
    by_pos = {}
    for p, k, v in edits:
        by_pos.setdefault(p % len(data), (k, v))
    for pos, (kind, value) in sorted(by_pos.items(), reverse=True):
        touched.add(pos)
        if kind == "flip":
            buf[pos] ^= value or 1
        elif kind == "delete":
            del buf[pos]
        else:
            buf.insert(pos, value)
    return bytes(buf), touched


edit = st.tuples(st.integers(0, 10**6), st.sampled_from(["flip", "delete", "insert"]), st.integers(0, 255))


@SETTINGS
@given(n=st.integers(1, 60), edits=st.lists(edit, max_size=25), cuts=st.lists(st.integers(0, 3000), max_size=8))
def test_binary_corruption_never_reaches_the_data_and_untouched_frames_all_arrive(n, edits, cuts):
    seq, t, accel, temp, gyro = samples(n, seed=n)
    clean = fr.encode_binary(seq, accel, temp, gyro)
    dirty, touched = corrupt(clean, edits)
    parser = fr.BinaryParser(200.0)
    got_seq, got_accel, got_temp = feed_in_chunks(parser, dirty, cuts)
    sent = dict(zip(seq.tolist(), np.asarray(accel, np.float32)))
    for s, a in zip(got_seq.tolist(), got_accel):
        assert np.array_equal(np.float32(a), sent[s]), "a corrupted frame reached the data"
    untouched = {i for i in range(n) if not any(i * 40 <= p < (i + 1) * 40 for p in touched)}
    assert untouched <= set(got_seq.tolist())
    c = parser.counters
    if len(got_seq):
        assert c.dropped == int(got_seq.max()) + 1 - len(set(got_seq.tolist())) - int(got_seq.min())
    assert c.frames * 40 + c.skipped_bytes + parser.pending == len(dirty)


@SETTINGS
@given(n=st.integers(1, 40), data=st.data(), cuts=st.lists(st.integers(0, 4000), max_size=8))
def test_ascii_single_corruption_per_line_never_reaches_the_data(n, data, cuts):
    seq, t, accel, temp, _ = samples(n, seed=n)
    clean = fr.encode_ascii(seq, t, accel, temp)
    starts = [i for i in range(len(clean)) if clean[i] == ord("$")] + [len(clean)]
    # XOR-8 detects any one substituted, inserted or deleted byte per line (see the module docstring).
    lines_hit = data.draw(st.sets(st.integers(0, n - 1)))
    edits = []
    for i in lines_hit:
        pos = data.draw(st.integers(starts[i], starts[i + 1] - 1))
        edits.append((pos, data.draw(st.sampled_from(["flip", "delete", "insert"])), data.draw(st.integers(0, 255))))
    dirty, _ = corrupt(clean, edits)
    parser = fr.AsciiParser()
    got_seq, got_accel, _ = feed_in_chunks(parser, dirty, cuts)
    assert len(set(got_seq.tolist())) == len(got_seq)
    for s, a in zip(got_seq.tolist(), got_accel):
        np.testing.assert_allclose(a, accel[s], atol=1e-9)
    # A byte inserted right after a line's "\n" lands between lines and spoils nothing.
    assert set(range(n)) - lines_hit <= set(got_seq.tolist())
    c = parser.counters
    assert c.bad_checksum + c.malformed <= len(lines_hit)


def test_counters_report_what_was_lost():
    seq, t, accel, temp, gyro = samples(10)
    frames = [fr.encode_binary(seq[i:i + 1], accel[i:i + 1], temp[i:i + 1]) for i in range(10)]
    frames[3] = frames[3][:20] + bytes([frames[3][20] ^ 0xFF]) + frames[3][21:]  # bad CRC
    del frames[6]  # a gap in the sequence
    stream = b"\x00garbage" + b"".join(frames)
    p = fr.BinaryParser(200.0)
    got = p.feed(stream)
    assert got.seq.tolist() == [0, 1, 2, 4, 5, 7, 8, 9]
    assert p.counters.bad_checksum == 1
    assert p.counters.dropped == 2
    assert p.counters.skipped_bytes == 8 + 40
    np.testing.assert_allclose(got.t, got.seq / 200.0)


def test_a_restarted_device_is_not_a_huge_gap():
    p = fr.AsciiParser()
    p.feed(fr.encode_ascii([100, 101], [0.5, 0.505], np.zeros((2, 3)), [20, 20]))
    p.feed(fr.encode_ascii([0, 1], [0, 0.005], np.zeros((2, 3)), [20, 20]))
    assert p.counters.restarts == 1 and p.counters.dropped == 0


def test_a_line_with_a_non_numeric_field_and_a_right_checksum_is_malformed():
    body = b"IMU,1,0.005,0.1,0.2,nan,25.0"
    cs = 0
    for b in body:
        cs ^= b
    p = fr.AsciiParser()
    got = p.feed(b"$%s*%02X\r\n" % (body, cs) + fr.encode_ascii([2], [0.01], [[0, 0, 1]], [25]))
    assert got.seq.tolist() == [2]
    assert p.counters.malformed == 1


def test_unknown_format_is_refused():
    with pytest.raises(ValueError, match="ascii, ascii-gyro, binary"):
        fr.make_parser("nmea", 200)


def test_a_large_corrupted_batch_takes_the_vectorised_crc_path_and_still_rejects_every_bad_frame():
    n = 3000  # above the size at which the parser switches from zlib per frame to the vectorised CRC
    seq, t, accel, temp, gyro = samples(n, seed=7)
    rng = np.random.default_rng(7)
    a = np.frombuffer(fr.encode_binary(seq, accel, temp, gyro), np.uint8).copy()
    hit = rng.random(a.size) < 0.01
    a[hit] ^= rng.integers(1, 256, int(hit.sum()), dtype=np.uint8)
    p = fr.BinaryParser(200.0)
    got = p.feed(a.tobytes())
    clean_frames = ~hit.reshape(n, 40).any(axis=1)
    assert set(got.seq.tolist()) == set(np.flatnonzero(clean_frames).tolist())
    np.testing.assert_array_equal(got.accel.astype(np.float32), accel[got.seq].astype(np.float32))
    # A corrupted frame whose header survived is a bad checksum; one with a hit header is skipped bytes.
    header_intact = ~hit.reshape(n, 40)[:, :4].any(axis=1)
    expected = int((~clean_frames & header_intact).sum())
    assert expected <= p.counters.bad_checksum <= expected + 3  # + a header made up by corruption
    assert p.counters.dropped == n - len(got) - (n - 1 - int(got.seq.max())) - int(got.seq.min())


@pytest.mark.parametrize("fmt", fr.FORMATS)
def test_megabyte_feeds_lose_nothing_and_keep_at_most_one_unfinished_frame(fmt):
    n = 40_000
    seq, t, accel, temp, gyro = samples(n)
    data = fr.encode(fmt, seq, t, accel, temp, gyro)
    parser = fr.make_parser(fmt, 200.0)
    got = 0
    for i in range(0, len(data), 1 << 20):
        got += len(parser.feed(data[i:i + (1 << 20)]))
        assert parser.pending < 170
    assert got == n and parser.counters.skipped_bytes == 0


def line_with_checksum(body: bytes, lower=False) -> bytes:
    cs = 0
    for b in body:
        cs ^= b
    return b"$%s*%s\r\n" % (body, (b"%02x" if lower else b"%02X") % cs)


# Lines with a right checksum that the fast path must hand to the general one to count as malformed
# (or, for the lower-case checksum, accept as the general path does).
ODD_LINES = [line_with_checksum(b) for b in (b"IMU,1.5,0.1,0,0,1,25", b"IMU,-1,0.1,0,0,1,25", b"IMU,1,1e999,0,0,1,25",
                                             b"IMU,1,0.1,1.2.3,0,1,25", b"IMU,1,0.1,,0,1,25", b"IMU,1,0.1,0,0,1,25,7",
                                             b"IMU,1,0.1,0,0,1", b"IMU,3,0.1,e,0,1,25", b"IMU,,,,,,",
                                             b"IMU,4,0.1,0,0,1,2" + b"0" * 150,  # longer than a line may be
                                             # the sequence number is an unsigned integer of 1-19 digits, at most 2^63 - 1
                                             b"IMU,7.0,0.1,0,0,1,25", b"IMU,1e2,0.1,0,0,1,25", b"IMU,+7,0.1,0,0,1,25",
                                             b"IMU,9223372036854775808,0.1,0,0,1,25", b"IMU,18446744073709551616,0.1,0,0,1,25",
                                             b"IMU,9223372036854775807,0.1,0,0,1,25", b"IMU,9007199254740993,0.1,0,0,1,25",
                                             b"IMU,0009,0.1,0,0,1,25", b"IMU,12345678901234567890,0.1,0,0,1,25",
                                             # non-finite values; a duplicate of the sequence number 1 above
                                             b"IMU,2,0.1,-1e999,0,1,25", b"IMU,2,0.1,0,0,1,1e400", b"IMU,1,0.1,0,0,1,25")]
CUT_OFF = b"$IMU,5,0.02"  # bytes lost on the line: a line cut off before its checksum
ODD_LINES += [line_with_checksum(b"IMU,9,0.045,0.5,0,-1,25.5", lower=True), b"$IMU,9,0.045,0.5,0,-1,25.5*00\r\n", CUT_OFF]


@SETTINGS
@example(n=2, odd=[(1, CUT_OFF)], edits=[], cuts=[64 + len(CUT_OFF) + 10])  # feed ends in a cut-off line + a new one
@given(n=st.integers(0, 30), odd=st.lists(st.tuples(st.integers(0, 30), st.sampled_from(ODD_LINES)), max_size=3),
       edits=st.lists(edit, max_size=4), cuts=st.lists(st.integers(0, 3000), max_size=10))
def test_ascii_fast_path_decides_exactly_as_the_general_path(n, odd, edits, cuts):
    seq, t, accel, temp, _ = samples(n, seed=n)
    lines = [fr.encode_ascii(seq[i:i + 1], t[i:i + 1], accel[i:i + 1], temp[i:i + 1]) for i in range(n)]
    for pos, line in odd:
        lines.insert(min(pos, len(lines)), line)
    data, _ = corrupt(b"".join(lines), edits)
    results = []
    for fast in (True, False):
        parser = fr.AsciiParser()
        parser.fast = fast
        cut = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
        out, states = [], []
        for a, b in zip(cut, cut[1:]):
            out.append(parser.feed(data[a:b]))
            states.append((parser.counters.as_dict(), parser.pending))  # after every feed, not only the last
        got = [np.concatenate([getattr(f, k) for f in out]) if out else None for k in ("seq", "t", "accel", "temp")]
        results.append((got, states))
    (fast_got, fast_states), (gen_got, gen_states) = results
    assert fast_states == gen_states
    for a, b in zip(fast_got, gen_got):
        assert (a is None and b is None) or np.array_equal(a, b)


def test_ascii_fast_path_takes_a_clean_stream():
    seq, t, accel, temp, _ = samples(20)
    data = fr.encode_ascii(seq, t, accel, temp)
    parser = fr.AsciiParser()
    parser._parse_general = None  # any fall-back would raise
    got = parser.feed(data[:700])
    got2 = parser.feed(data[700:])
    assert got.seq.tolist() + got2.seq.tolist() == list(range(20)) and parser.pending == 0


# -- sequence numbers, status bits and non-finite values (issue 9, items 8-10, 12) ---------------

@pytest.mark.parametrize("n", [10, 300])  # a scan's worth (plain-int path) and a vectorised batch
def test_a_binary_sequence_that_wraps_inside_one_read_keeps_its_time_base(n):
    seq = (1 << 32) - n // 2 + np.arange(n)  # encoded modulo 2^32: ..., 4294967295, 0, 1, ...
    data = fr.encode_binary(seq, np.zeros((n, 3)), np.full(n, 25.0))
    p = fr.BinaryParser(200.0)
    got = p.feed(data)
    assert got.seq.tolist() == (seq % (1 << 32)).tolist()
    np.testing.assert_allclose(np.diff(got.t), 1 / 200.0, rtol=0, atol=1e-8)  # t ~ 2.1e7 s: its ulp is 4e-9 s
    assert got.t[0] == pytest.approx(int(seq[0]) / 200.0)
    assert p.counters.dropped == p.counters.restarts == 0
    more = p.feed(fr.encode_binary(seq[-1:] + 1, np.zeros((1, 3)), [25.0]))  # and across reads
    assert more.t[0] - got.t[-1] == pytest.approx(1 / 200.0)


def test_binary_frames_marked_invalid_or_not_finite_are_counted_and_never_returned():
    n = 8
    accel = np.full((n, 3), 0.5)
    status = np.full(n, fr.STATUS_OK, np.uint8)
    status[1] = 0x67  # accel x invalid
    status[2] = 0x07  # no accelerometer valid
    status[3] = 0x70  # gyros invalid: not checked, the engine uses no gyro
    accel[4, 1] = np.nan
    accel[5, 2] = np.inf
    gyro = np.zeros((n, 3))
    gyro[6, 0] = -np.inf
    p = fr.BinaryParser(200.0)
    got = p.feed(fr.encode_binary(np.arange(n), accel, np.full(n, 25.0), gyro, status=status))
    assert got.seq.tolist() == [0, 3, 7]
    c = p.counters
    assert (c.accel_invalid, c.non_finite, c.bad_checksum, c.dropped) == (2, 3, 0, 5)
    assert c.frames * 40 + c.skipped_bytes == n * 40


def test_a_cut_off_binary_frame_is_truncated_not_a_bad_checksum():
    seq, t, accel, temp, gyro = samples(5)
    frames = [fr.encode_binary(seq[i:i + 1], accel[i:i + 1], temp[i:i + 1]) for i in range(5)]
    frames[1] = frames[1][:23]  # the line lost the rest of frame 1: frame 2 starts inside its 40 bytes
    frames[3] = frames[3][:30] + bytes([frames[3][30] ^ 0x10]) + frames[3][31:]  # a flipped bit: bad CRC
    p = fr.BinaryParser(200.0)
    got = p.feed(b"".join(frames))
    assert got.seq.tolist() == [0, 2, 4]
    assert (p.counters.truncated, p.counters.bad_checksum) == (1, 1)


def test_a_cut_off_ascii_line_is_counted_as_truncated():
    seq, t, accel, temp, _ = samples(4)
    lines = [fr.encode_ascii(seq[i:i + 1], t[i:i + 1], accel[i:i + 1], temp[i:i + 1]) for i in range(4)]
    lines[1] = lines[1][:25]  # cut before its checksum
    lines[2] = lines[2][:-3] + b"\r\n"  # cut inside "*HH"
    p = fr.AsciiParser()
    got = p.feed(b"".join(lines))
    assert got.seq.tolist() == [0, 3]
    assert (p.counters.truncated, p.counters.bad_checksum, p.counters.malformed) == (2, 0, 0)
    assert p.counters.skipped_bytes == len(lines[1]) + len(lines[2])


@pytest.mark.parametrize("fmt", fr.FORMATS)
def test_a_repeated_sequence_number_is_a_duplicate_not_a_restart(fmt):
    seq = np.array([0, 1, 1, 2, 3, 3, 3, 4])
    data = fr.encode(fmt, seq, seq / 200.0, np.zeros((8, 3)), np.full(8, 25.0))
    p = fr.make_parser(fmt, 200.0)
    got = p.feed(data)
    assert got.seq.tolist() == [0, 1, 2, 3, 4]
    assert (p.counters.duplicates, p.counters.restarts, p.counters.dropped) == (3, 0, 0)


def test_ascii_sequence_numbers_are_exact_unsigned_integers():
    import warnings

    bodies = [b"IMU,9007199254740993,0.1,0,0,1,25", b"IMU,9223372036854775807,0.2,0,0,1,25",
              b"IMU,7.0,0.3,0,0,1,25", b"IMU,1e2,0.3,0,0,1,25", b"IMU,+7,0.3,0,0,1,25",
              b"IMU,18446744073709551616,0.3,0,0,1,25", b"IMU,-1,0.3,0,0,1,25"]
    for fast in (True, False):
        p = fr.AsciiParser()
        p.fast = fast
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # 2^64 must not be a numpy overflow warning either
            got = p.feed(b"".join(line_with_checksum(b) for b in bodies))
        assert got.seq.tolist() == [2**53 + 1, 2**63 - 1]
        assert p.counters.malformed == 5


@SETTINGS
@given(status=st.lists(st.integers(0, 255), min_size=1, max_size=300),
       bad=st.lists(st.tuples(st.integers(0, 299), st.integers(0, 5), st.sampled_from([np.nan, np.inf, -np.inf])), max_size=6),
       cuts=st.lists(st.integers(0, 12000), max_size=6))
def test_binary_zlib_and_vectorised_crc_paths_decide_alike_on_status_bits_and_non_finite_values(status, bad, cuts):
    """The two CRC paths (zlib per frame below 256 candidates, vectorised above) are one parser:
    same frames, same counters, whatever the status bits and values; and the counters say exactly
    which frames the status byte or a non-finite value rejected."""
    n = len(status)
    vals = np.full((n, 6), 0.25)
    for i, j, v in bad:
        if i < n:
            vals[i, j] = v
    data = fr.encode_binary(np.arange(n), vals[:, 3:], np.full(n, 25.0), vals[:, :3], status=np.array(status, np.uint8))
    results = []
    for threshold in (0, 10**9):
        old, fr._VECTOR_CRC_FROM = fr._VECTOR_CRC_FROM, threshold
        try:
            p = fr.BinaryParser(200.0)
            seq, accel, _ = feed_in_chunks(p, data, cuts)
        finally:
            fr._VECTOR_CRC_FROM = old
        results.append((seq.tolist(), accel.tolist(), p.counters.as_dict()))
    assert results[0] == results[1]
    accel_ok = (np.array(status) & 0x70) == 0x70
    finite = np.isfinite(vals).all(axis=1)
    c = results[0][2]
    assert c["accel_invalid"] == int((~accel_ok).sum()) and c["non_finite"] == int((accel_ok & ~finite).sum())
    assert results[0][0] == np.flatnonzero(accel_ok & finite).tolist()


@pytest.mark.parametrize("fast", [True, False])
def test_the_ascii_gyro_variant_carries_the_gyro_readings(fast):
    """`ascii-gyro` (docs/stations.md): `$IMG,<seq>,<t>,<ax>,<ay>,<az>,<gx>,<gy>,<gz>,<temp>*CS`, gyro in
    rad/s with 9 decimals, decoded alike on the fast and the general path."""
    seq, t, accel, temp, gyro = samples(25, seed=4)
    data = fr.encode("ascii-gyro", seq, t, accel, temp, gyro)
    assert data.startswith(b"$IMG,0,0.000000,") and data.count(b"\r\n") == 25
    assert data.split(b"\r\n")[0].split(b"*")[0].count(b",") == 9
    p = fr.make_parser("ascii-gyro", 200.0)
    p.fast = fast
    got = p.feed(data)
    assert list(got.seq) == list(seq)
    np.testing.assert_allclose(got.t, t, atol=1e-6)
    np.testing.assert_allclose(got.accel, accel, atol=1e-9)
    np.testing.assert_allclose(got.gyro, gyro, atol=1e-9)
    np.testing.assert_allclose(got.temp, temp, atol=0.006)
    assert p.counters.frames == 25 and p.counters.skipped_bytes == 0


def test_the_documented_ascii_gyro_line_parses_and_the_plain_line_is_not_one():
    line = b"$IMG,1234,6.170000,0.000012345,-0.000021000,-0.999987654,0.000072921,-0.000001000,0.523598776,25.03*"
    body = line[1:-1]
    cs = 0
    for b in body:
        cs ^= b
    p = fr.make_parser("ascii-gyro", 200.0)
    got = p.feed(line + b"%02X\r\n" % cs)
    assert list(got.seq) == [1234]
    np.testing.assert_allclose(got.gyro, [[0.000072921, -0.000001, 0.523598776]])
    np.testing.assert_allclose(got.accel, [[0.000012345, -0.000021, -0.999987654]])
    # an accelerometer-only line on a gyro stream (and a gyro line on a plain one) is no sample
    plain = fr.encode("ascii", [1235], [6.175], [[0.0, 0.0, -1.0]], [25.0])
    assert len(p.feed(plain)) == 0 and p.counters.malformed == 1
    q = fr.make_parser("ascii", 200.0)
    assert len(q.feed(fr.encode("ascii-gyro", [1], [0.005], [[0.0, 0.0, -1.0]], [25.0], [[0.1, 0.2, 0.3]]))) == 0
    assert q.counters.malformed == 1
