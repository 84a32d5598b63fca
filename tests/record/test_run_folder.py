"""The run folder's writers and readers: naming, journal, samples in blocks, repair after a kill."""

from __future__ import annotations

import json
from datetime import datetime, timezone

import numpy as np
import pytest

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.record import events
from tiltlab.engine.record import run_folder as rf
from tiltlab.engine.record import sample_file as samplefile


def test_run_folders_are_named_by_utc_time_and_procedure(tmp_path):
    now = datetime(2026, 12, 12, 7, 15, 0, tzinfo=timezone.utc)
    a = rf.new_run_dir(tmp_path / "runs", "paper-triaxial-8step", now)
    b = rf.new_run_dir(tmp_path / "runs", "paper-triaxial-8step", now)
    assert a.name == "20261212T071500Z-paper-triaxial-8step"
    assert b.name == "20261212T071500Z-paper-triaxial-8step-2"
    assert rf.new_run_dir(tmp_path, "a/b c", now).name == "20261212T071500Z-a-b-c"


def test_sources_are_copied_byte_for_byte(tmp_path):
    p, s = tmp_path / "p.yaml", tmp_path / "s.yaml"
    p.write_bytes(b"tiltlab: 1\r\n# caf\xc3\xa9\n")
    s.write_bytes(b"station: x\n")
    rf.copy_sources(tmp_path, p, s)
    assert (tmp_path / "procedure.yaml").read_bytes() == p.read_bytes()
    assert (tmp_path / "station.yaml").read_bytes() == s.read_bytes()


def test_journal_events_have_time_wall_clock_and_name(tmp_path):
    j = rf.Journal(tmp_path / "journal.jsonl")
    j.write("run_start", 0.0, journal_format=1, procedure="p", seed=np.int64(3))
    others = {f: None for f in events.MEASUREMENT.required if f != "expected_g"}
    j.write("measurement", 12.3456789, expected_g={"x": np.float64(1e-6), "y": float("nan")}, **others)
    j.sync()
    lines = (tmp_path / "journal.jsonl").read_text().splitlines()
    first, second = (json.loads(x) for x in lines)
    assert first["event"] == "run_start" and first["seed"] == 3 and first["t"] == 0.0
    assert datetime.fromisoformat(first["wall"].replace("Z", "+00:00")).tzinfo is not None
    assert second["t"] == 12.345679 and second["expected_g"] == {"x": 1e-6, "y": None}  # JSON has no NaN
    j.close()


def test_the_writer_takes_only_the_events_engine_events_declares_with_their_fields(tmp_path):
    j = rf.Journal(tmp_path / "journal.jsonl")
    with pytest.raises(ValueError, match="not declared"):
        j.write("measurment", 1.0, id=0)
    with pytest.raises(ValueError, match="lacks reason, source"):
        j.write("fault", 1.0, step=2)
    j.close()
    assert (tmp_path / "journal.jsonl").read_text() == ""  # nothing half-written


def test_a_journal_of_a_newer_format_is_refused_by_its_readers(tmp_path):
    from tiltlab.reports.analysis.journal import RunFolderError, read_run

    (tmp_path / "journal.jsonl").write_text(json.dumps({"t": 0, "wall": "x", "event": "run_start", "procedure": "p",
                                                        "journal_format": events.FORMAT + 1}) + "\n")
    with pytest.raises(RunFolderError, match="newer than this tiltlab reads"):
        read_run(tmp_path)
    with pytest.raises(DiagnosticError) as e:
        rf.resume_point(tmp_path)
    assert e.value.diagnostics[0].code == "E506"


def _block(n, t0=0.0, seed=0):
    seq = np.arange(n)
    accel = np.random.default_rng(seed).normal(0.0, 1e-3, (n, 3)) + [0.0, 0.0, -1.0]
    return seq, t0 + seq / 200.0, accel, np.full(n, 25.0)


def test_samples_are_fixed_binary_records_a_numpy_user_reads_in_one_line(tmp_path):
    from tiltlab.reports.analysis.samples import HEADER_BYTES, SAMPLE_DTYPE, read

    w = rf.SampleWriter(tmp_path / "samples.rec")
    seq, t, accel, temp = _block(5)
    w.add(seq[:2], t[:2], accel[:2], temp[:2])
    w.add(seq[2:], t[2:] + 1e-9, accel[2:], temp[2:])
    assert (tmp_path / "samples.rec").read_bytes() == samplefile.HEADER  # nothing before a flush
    w.flush()
    w.close()
    assert (tmp_path / "samples.rec").stat().st_size == 128 + 5 * 48
    raw = np.fromfile(tmp_path / "samples.rec", dtype=SAMPLE_DTYPE, offset=HEADER_BYTES)
    assert np.array_equal(raw["seq"], seq) and raw["seq"].dtype == np.int64
    assert np.array_equal(raw["t_s"], np.round(t, 6))  # to the microsecond, as windows select
    assert np.array_equal(raw["az_g"], accel[:, 2])  # float64, exact
    assert np.array_equal(read(tmp_path / "samples.rec"), raw)
    # byte for byte what the docs say: little-endian int64 seq, then five float64
    b = (tmp_path / "samples.rec").read_bytes()[128 + 48:128 + 96]
    assert int.from_bytes(b[:8], "little") == 1
    assert np.frombuffer(b[40:], "<f8")[0] == 25.0
    # a second writer appends without a second header
    w2 = rf.SampleWriter(tmp_path / "samples.rec")
    w2.add(*_block(1, 10.0))
    w2.close()
    assert rf.read_samples(tmp_path)["t"].tolist()[-1] == 10.0 and samplefile.count(tmp_path / "samples.rec") == 6


def test_a_file_that_is_not_samples_rec_is_refused(tmp_path):
    (tmp_path / "samples.rec").write_bytes(b"\0" * 200)
    with pytest.raises(ValueError, match="not a tiltlab sample file"):
        rf.read_samples(tmp_path / "samples.rec")
    with pytest.raises(ValueError, match="not a tiltlab sample file"):
        rf.SampleWriter(tmp_path / "samples.rec")  # never appended to
    (tmp_path / "samples.rec").write_bytes(b"TILTLAB SAMPLES v2\n" + b" " * 109)
    with pytest.raises(ValueError, match="newer sample format"):
        rf.read_samples(tmp_path / "samples.rec")


def test_repair_cuts_a_torn_record_and_keeps_every_whole_one(tmp_path):
    w = rf.SampleWriter(tmp_path / "samples.rec")
    w.add(*_block(4))
    w.close()
    whole = (tmp_path / "samples.rec").read_bytes()
    with open(tmp_path / "samples.rec", "ab") as f:
        f.write(whole[128:128 + 30])  # a kill inside the next block's first record
    assert len(rf.read_samples(tmp_path)["seq"]) == 4  # readers trust whole records only
    assert rf.last_sample_time(tmp_path / "samples.rec") == 0.015
    assert "samples.rec: 4 sample(s), the last at t 0.015 s; 30 byte(s) of a torn record" in rf.describe_kept(tmp_path)
    assert rf.repair(tmp_path) == {"journal.jsonl": 0, "samples.rec": 30}
    assert (tmp_path / "samples.rec").read_bytes() == whole
    assert rf.repair(tmp_path) == {"journal.jsonl": 0, "samples.rec": 0}  # idempotent
    with open(tmp_path / "samples.rec", "ab") as f:
        f.write(whole[128:128 + 30])
    w = rf.SampleWriter(tmp_path / "samples.rec")  # a writer opened without repair appends aligned too
    w.add(*_block(1, 5.0))
    w.close()
    assert rf.read_samples(tmp_path)["t"].tolist() == [0.0, 0.005, 0.01, 0.015, 5.0]
    (tmp_path / "samples.rec").write_bytes(samplefile.HEADER[:50])  # killed inside the header
    assert rf.sample_count(tmp_path / "samples.rec") == 0 and rf.last_sample_time(tmp_path / "samples.rec") is None
    rf.repair(tmp_path)
    assert (tmp_path / "samples.rec").read_bytes() == samplefile.HEADER


def test_a_folder_keeps_its_own_sample_format(tmp_path):
    new, old = tmp_path / "new", tmp_path / "old"
    new.mkdir()
    old.mkdir()
    (old / "samples.csv").write_text(rf.SAMPLES_HEADER)
    assert rf.samples_path(new).name == "samples.rec" and type(rf.open_sample_writer(new)) is rf.SampleWriter
    w = rf.open_sample_writer(old)  # resumed: appended as it was written
    assert type(w) is rf.CsvSampleWriter and w.path == old / "samples.csv"
    w.close()
    assert not (old / "samples.rec").exists()


def test_a_kill_mid_write_leaves_whole_records_after_repair(tmp_path):
    """SIGKILL at random moments into a writer appending large blocks: after repair the file is the
    header and whole records, each one of those the writer handed over, in order."""
    import os
    import signal
    import subprocess
    import sys
    import time

    code = ("import numpy as np, sys\n"
            "from tiltlab.engine.record.run_folder import SampleWriter\n"
            "w = SampleWriter(sys.argv[1])\n"
            "n, k = 20000, 0\n"
            "while True:\n"
            "    seq = np.arange(k, k + n)\n"
            "    w.add(seq, seq / 200.0, np.column_stack([seq * 1.0, -seq * 1.0, seq * 0.5]), np.full(n, 25.0))\n"
            "    w.flush()\n"
            "    k += n\n"
            "    if k == n: print('go', flush=True)\n")
    for i, delay in enumerate((0.0, 0.003, 0.011)):
        d = tmp_path / str(i)
        d.mkdir()
        p = subprocess.Popen([sys.executable, "-c", code, str(d / "samples.rec")], stdout=subprocess.PIPE)
        assert p.stdout.readline() == b"go\n"
        time.sleep(delay)
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        p.stdout.close()
        rf.repair(d)
        size = (d / "samples.rec").stat().st_size
        assert (size - 128) % 48 == 0
        s = rf.read_samples(d)
        assert len(s["seq"]) >= 20000
        assert np.array_equal(s["seq"], np.arange(len(s["seq"])))
        assert np.array_equal(s["ax"], s["seq"] * 1.0) and np.array_equal(s["az"], s["seq"] * 0.5)


def test_an_older_folders_samples_csv_is_appended_in_blocks_with_ten_significant_digits(tmp_path):
    w = rf.CsvSampleWriter(tmp_path / "samples.csv")
    seq = np.arange(5)
    t = seq / 200.0
    accel = np.column_stack([np.full(5, 1.23456789012e-6), np.zeros(5), np.full(5, -0.99999876543219)])
    w.add(seq[:2], t[:2], accel[:2], np.full(2, 25.0))
    w.add(seq[2:], t[2:], accel[2:], np.full(3, 25.0123))
    assert (tmp_path / "samples.csv").read_text() == rf.SAMPLES_HEADER  # nothing before a flush
    w.flush()
    lines = (tmp_path / "samples.csv").read_text().splitlines()
    assert lines[0] == rf.SAMPLES_HEADER.strip()
    assert lines[1] == "0,0.000000,1.23456789e-06,0,-0.9999987654,25.000"
    assert lines[5] == "4,0.020000,1.23456789e-06,0,-0.9999987654,25.012"
    w.close()
    back = rf.read_samples(tmp_path / "samples.csv")
    assert np.array_equal(back["seq"], seq) and np.allclose(back["t"], t)
    assert back["az"][0] == pytest.approx(-0.9999987654, abs=1e-12)
    # a second writer appends without a second header
    w2 = rf.CsvSampleWriter(tmp_path / "samples.csv")
    w2.add(np.array([0]), np.array([1.0]), np.zeros((1, 3)), np.array([25.0]))
    w2.close()
    assert (tmp_path / "samples.csv").read_text().count("seq,") == 1


def test_repair_cuts_what_a_kill_left_half_written(tmp_path):
    (tmp_path / "journal.jsonl").write_text('{"t": 0, "event": "run_start"}\n{"t": 1, "ev')
    (tmp_path / "samples.csv").write_text(rf.SAMPLES_HEADER + "0,0.000000,0,0,-1,25.000\n1,0.005000,0,0,-1,25")
    assert len(rf.read_journal(tmp_path / "journal.jsonl")) == 1
    assert len(rf.read_samples(tmp_path / "samples.csv")["seq"]) == 1
    assert rf.last_sample_time(tmp_path / "samples.csv") == 0.0  # the cut row is not trusted
    removed = rf.repair(tmp_path)
    assert removed == {"journal.jsonl": len('{"t": 1, "ev'), "samples.csv": len("1,0.005000,0,0,-1,25")}
    assert (tmp_path / "journal.jsonl").read_text().endswith("}\n")
    assert rf.repair(tmp_path) == {"journal.jsonl": 0, "samples.csv": 0}  # idempotent


def test_read_samples_rejects_a_file_that_is_not_one(tmp_path):
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a tiltlab samples file"):
        rf.read_samples(tmp_path / "x.csv")


def test_the_binary_twin_holds_the_same_rows_as_the_csv(tmp_path):
    w = rf.CsvSampleWriter(tmp_path / "samples.csv")
    seq = np.arange(7)
    w.add(seq, seq / 200.0 + 1e-13, np.random.default_rng(0).normal(size=(7, 3)), np.full(7, 25.0))
    w.close()
    csv = rf.read_samples(tmp_path / "samples.csv")
    bin_ = np.fromfile(tmp_path / "samples.bin", dtype="<f8").reshape(-1, 6)
    assert np.array_equal(bin_[:, 0], csv["seq"]) and np.array_equal(bin_[:, 1], csv["t"])  # t to 1 us, as printed
    assert np.allclose(bin_[:, 4], csv["az"], rtol=1e-9)


def test_repair_brings_the_binary_twin_back_to_the_csv(tmp_path):
    w = rf.CsvSampleWriter(tmp_path / "samples.csv")
    w.add(np.arange(4), np.arange(4) / 200.0, np.zeros((4, 3)), np.full(4, 25.0))
    w.close()
    full = (tmp_path / "samples.bin").read_bytes()
    (tmp_path / "samples.bin").write_bytes(full[: 2 * rf.BIN_ROW])  # killed before the twin caught up
    rf.repair(tmp_path)
    assert (tmp_path / "samples.bin").read_bytes() == full
    (tmp_path / "samples.bin").write_bytes(full + b"\0" * 20)  # a torn record ahead
    rf.repair(tmp_path)
    assert (tmp_path / "samples.bin").read_bytes() == full


def test_repair_cuts_each_units_torn_last_record_too(tmp_path):
    """A station with several units: a kill may tear the last record of any unit's samples.rec."""
    w = rf.SampleWriter(tmp_path / "samples.rec")
    w.add(np.arange(2), np.array([0.0, 0.005]), np.zeros((2, 3)), np.zeros(2))
    w.close()
    unit = tmp_path / "units" / "right"
    unit.mkdir(parents=True)
    w = rf.SampleWriter(unit / "samples.rec")
    w.add(np.arange(3), np.array([0.0, 0.01, 0.02]), np.zeros((3, 3)), np.zeros(3))
    w.close()
    with open(unit / "samples.rec", "ab") as f:
        f.write(b"\0" * 17)  # a record a kill cut
    (tmp_path / "journal.jsonl").write_text("")
    assert rf.repair(tmp_path) == {"journal.jsonl": 0, "samples.rec": 0, "units/right/samples.rec": 17}
    assert rf.sample_count(unit / "samples.rec") == 3
