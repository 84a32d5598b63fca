"""samples.rec with gyro fields (v2, written where the station has a gyro), beside the v1 records."""

import math

import numpy as np
import pytest

from tiltlab.engine.record import run_folder as rf
from tiltlab.engine.record import sample_file as samplefile

DEG = math.pi / 180


def block(n, t0=0.0):
    seq = np.arange(n, dtype=np.int64)
    t = t0 + np.arange(n) * 0.005
    accel = np.column_stack([np.full(n, 0.1), np.linspace(-1, 1, n), np.full(n, 0.5)])
    gyro = np.column_stack([np.full(n, 10 * DEG), np.linspace(-2, 2, n) * DEG, np.full(n, 1e-5)])
    return seq, t, accel, np.full(n, 25.0), gyro


def test_a_gyro_writer_writes_72_byte_records_with_the_rate_in_deg_per_s(tmp_path):
    path = tmp_path / "samples.rec"
    w = rf.SampleWriter(path, gyro=True)
    seq, t, accel, temp, gyro = block(5)
    w.add(seq[:2], t[:2], accel[:2], temp[:2], gyro[:2])
    w.add(seq[2:], t[2:], accel[2:], temp[2:], gyro[2:])
    w.close()
    raw = path.read_bytes()
    assert raw[:19] == b"TILTLAB SAMPLES v2\n" and len(raw) == 128 + 5 * 72
    assert raw[19:128].rstrip() == b"header 128 B, then 72-byte LE records: seq<i8, then <f8 t_s ax_g ay_g az_g temp_degC gx_dps gy_dps gz_dps"
    rec = np.fromfile(path, offset=128, dtype=[(c, "<i8" if c == "seq" else "<f8") for c in samplefile.GYRO_COLUMNS])
    np.testing.assert_array_equal(rec["seq"], seq)
    np.testing.assert_allclose(rec["gx_dps"], 10.0, rtol=1e-15)
    np.testing.assert_allclose(rec["gy_dps"], np.linspace(-2, 2, 5), rtol=1e-15)
    np.testing.assert_array_equal(rec["az_g"], accel[:, 2])
    np.testing.assert_array_equal(samplefile.read(path), rec.astype(samplefile.GYRO_DTYPE))
    d = rf.read_samples(path)
    np.testing.assert_allclose(d["gz"], 1e-5 / DEG, rtol=1e-15)
    assert rf.sample_count(path) == 5 and rf.last_sample_time(path) == pytest.approx(0.02)


def test_a_torn_gyro_record_is_ignored_and_cut_by_repair(tmp_path):
    path = tmp_path / "samples.rec"
    w = rf.SampleWriter(path, gyro=True)
    w.add(*block(3))
    w.close()
    with open(path, "ab") as f:
        f.write(b"\0" * 50)  # a kill inside the fourth record
    assert rf.sample_count(path) == 3
    assert rf.repair(tmp_path)["samples.rec"] == 50
    assert path.stat().st_size == 128 + 3 * 72
    w2 = rf.SampleWriter(path, gyro=False)  # a resumed run appends in the file's own layout: no gyro given, NaN
    w2.add(*block(2, 1.0)[:4])
    w2.close()
    assert rf.sample_count(path) == 5 and np.isnan(rf.read_samples(path)["gx"][3:]).all()


def test_a_v1_file_stays_v1_and_reads_as_before(tmp_path):
    path = tmp_path / "samples.rec"
    w = rf.SampleWriter(path)
    w.add(*block(4)[:4])
    w.close()
    assert path.read_bytes()[:128] == samplefile.HEADER and path.stat().st_size == 128 + 4 * 48
    assert "gx" not in rf.read_samples(path)
    m, seq = samplefile.matrix(path)
    assert m.shape == (4, 6)


def test_the_reports_see_the_gyro_columns_of_a_v2_file(tmp_path):
    from tiltlab.reports.analysis.samples import load_samples

    w = rf.SampleWriter(tmp_path / "samples.rec", gyro=True)
    seq, t, accel, temp, gyro = block(6)
    w.add(seq, t, accel, temp, gyro)
    w.close()
    s = load_samples(tmp_path)
    np.testing.assert_array_equal(s.accel, accel)
    np.testing.assert_allclose(s.gyro, gyro / DEG, rtol=1e-15)  # deg/s, as the file has them
    assert load_samples(tmp_path).gyro is not None


def test_a_header_cut_in_the_first_write_is_written_again_in_the_writers_layout(tmp_path):
    path = tmp_path / "samples.rec"
    path.write_bytes(samplefile.HEADER[:10])  # "TILTLAB SA": either layout's beginning
    w = rf.SampleWriter(path, gyro=True)
    w.add(*block(2))
    w.close()
    assert path.read_bytes()[:19] == b"TILTLAB SAMPLES v2\n" and path.stat().st_size == 128 + 2 * 72
