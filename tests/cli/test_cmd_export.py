"""`tiltlab export RUN_DIR --format csv [-o FILE]`: a run's samples.rec as the samples.csv runs used to
write, through the real CLI; and the fast paths (block formatting, the C CSV parser) against the slow
ones (a struct per record as docs/run-folder.md lays it out, `%` and float() per field)."""

from __future__ import annotations

import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.record import run_folder as rf
from tiltlab.reports.analysis.samples import parse_csv
from tiltlab.reports.render.export import csv_chunks
from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run


def tiltlab(*args):
    return subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", *map(str, args)],
                          capture_output=True, timeout=120)


def _run(path: Path, sample_format="rec") -> Path:
    ms = [SynthMeasurement(expected_g={"x": 9e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2)]
    return make_run(path, SynthRun(ms, dwell=2.0, seed=4, sample_format=sample_format))


def test_export_prints_the_csv_and_writes_it_with_o(tmp_path):
    run = _run(tmp_path / "run")
    p = tiltlab("export", run)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.decode().splitlines()
    assert lines[0] == "seq,t_s,ax_g,ay_g,az_g,temp_degC" and len(lines) == 1 + rf.sample_count(run / "samples.rec")
    assert lines[1].startswith("0,0.000000,") and lines[1].endswith(",25.000")
    p = tiltlab("export", run, "--format", "csv", "-o", tmp_path / "out.csv")
    assert p.returncode == 0 and p.stdout == b"", p.stderr
    assert (tmp_path / "out.csv").read_bytes() == tiltlab("export", run).stdout
    assert not (tmp_path / "out.csv.tmp").exists()


def test_an_older_folders_samples_csv_is_exported_byte_for_byte(tmp_path):
    run = _run(tmp_path / "old", sample_format="csv")
    assert tiltlab("export", run).stdout == (run / "samples.csv").read_bytes()


def test_the_export_of_a_run_is_the_csv_the_old_writer_wrote(tmp_path):
    """The same batches through CsvSampleWriter (samples.csv as runs wrote it before samples.rec) and
    SampleWriter: the export of the binary file is that CSV, byte for byte."""
    old, new = tmp_path / "old", tmp_path / "new"
    for d in (old, new):
        d.mkdir()
        (d / "journal.jsonl").write_text("")
    w_old, w_new = rf.CsvSampleWriter(old / "samples.csv"), rf.SampleWriter(new / "samples.rec")
    rng = np.random.default_rng(3)
    k = 0
    for n in (1, 7, 40, 3):
        seq = np.arange(k, k + n)
        t = seq * 0.005 + rng.uniform(-1e-7, 1e-7, n)  # the scan clock's float noise
        accel = rng.normal(0.0, 1e-4, (n, 3)) * 10.0 ** rng.integers(-6, 1, (n, 1)) + [0, 0, -1]
        temp = 25.0 + rng.normal(0, 0.01, n)
        for w in (w_old, w_new):
            w.add(seq, t, accel, temp)
        k += n
    for w in (w_old, w_new):
        w.close()
    assert b"".join(csv_chunks(new, rows=5)) == (old / "samples.csv").read_bytes()


def test_bad_input_is_a_clear_error_with_exit_1(tmp_path):
    run = _run(tmp_path / "run")
    p = tiltlab("export", tmp_path)
    assert p.returncode == 1 and b"not a run folder (no journal.jsonl)" in p.stderr and b"Traceback" not in p.stderr
    p = tiltlab("export", run, "--format", "parquet")
    assert p.returncode == 1 and b"unknown format 'parquet' (known: csv)" in p.stderr and p.stdout == b""
    (run / "samples.rec").write_bytes(b"not samples" * 20)
    p = tiltlab("export", run, "-o", tmp_path / "x.csv")
    assert p.returncode == 1 and b"not a tiltlab sample file" in p.stderr and b"Traceback" not in p.stderr
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "x.csv.tmp").exists()


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
record = st.tuples(st.integers(0, 2**53 - 1), st.floats(0.0, 1e7), finite, finite, finite,
                   st.floats(-300.0, 300.0))


@settings(max_examples=60, deadline=None)
@given(st.lists(record, max_size=40), st.integers(1, 9))
def test_export_parsed_back_is_the_records_to_the_printed_precision(records, rows):
    """Fast paths against slow ones: the export (blocks of `rows` records, one `%` each) is the CSV
    formatted one field at a time from the records read by struct as the docs lay them out; the
    reports' C parser (parse_csv) reads it back as float() per field does; and that is the binary
    record to the printed precision (seq and the microsecond t_s exactly)."""
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        w = rf.SampleWriter(d / "samples.rec")
        if records:
            a = np.array(records, dtype=object)
            w.add(np.array(a[:, 0], np.int64), np.array(a[:, 1], float), np.array(a[:, 2:5], float),
                  np.array(a[:, 5], float))
        w.close()
        raw = (d / "samples.rec").read_bytes()[128:]
        recs = [struct.unpack_from("<q5d", raw, 48 * i) for i in range(len(raw) // 48)]
        assert len(recs) == len(records)
        text = b"".join(csv_chunks(d, rows=rows))
        slow = "seq,t_s,ax_g,ay_g,az_g,temp_degC\n" + "".join(
            f"{r[0]:d},{r[1]:.6f},{r[2]:.10g},{r[3]:.10g},{r[4]:.10g},{r[5]:.3f}\n" for r in recs)
        assert text.decode() == slow
        (d / "samples.csv").write_bytes(text)
        fast = parse_csv(d / "samples.csv")
        by_field = [[float(x) for x in ln.split(",")] for ln in slow.splitlines()[1:]]
        assert fast.shape == (len(recs), 6)
        assert fast.tolist() == by_field or (not by_field and fast.size == 0)
        for row, r in zip(by_field, recs):
            assert row[0] == r[0] and row[1] == r[1]  # t_s was rounded to the microsecond when written
            assert row[2:5] == [float(f"{v:.10g}") for v in r[2:5]]
