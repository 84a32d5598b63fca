"""A run on a station with a gyro triad records its readings in samples.rec (v2, deg/s)."""

import math
from pathlib import Path

import numpy as np
import pytest

from tiltlab.engine.app import session
from tiltlab.engine.record import run_folder as rf
from tiltlab.engine.record import sample_file as samplefile

ROOT = Path(__file__).resolve().parents[2]
EARTH_DPH = 15.041


def test_a_rate_segment_is_in_the_gyro_columns_of_the_sample_file(tmp_path):
    proc = tmp_path / "spin.yaml"
    proc.write_text(f"""\
tiltlab: 1
procedure: spin
station: {ROOT / 'procedures/stations/rate-table.yaml'}
steps:
  - start imu
  - sample 2 s as still
  - rotate outer at 90 deg/s for 10 s
  - stop imu
""")
    result = session.start(str(proc), out=tmp_path / "runs", seed=1, reports=False)
    run = Path(result.run_dir)
    path = run / "samples.rec"
    assert path.read_bytes()[:19] == b"TILTLAB SAMPLES v2\n"
    d = rf.read_samples(path)
    assert rf.sample_count(path) == d["t"].shape[0] > 2000
    still = d["t"] < 1.9
    # at rest, z up: the earth's vertical rate Ω·sin(48.1°) plus the z bias 3.2 deg/h and G_z·1 g
    z_still = d["gz"][still].mean() * 3600
    assert z_still == pytest.approx(EARTH_DPH * math.sin(math.radians(48.1)) + 3.2 + 0.5, abs=2.0)
    # while the outer frame turns at 90 deg/s about z, the z gyro reads it through its scale factor and
    # K2, on top of what it read at rest (the earth's vertical rate turns with nothing about z)
    turning = (d["t"] > 4.0) & (d["t"] < 10.0)
    expect = 90.0 * (1 + 120e-6) + 0.2e-6 * 90.0 ** 2 + z_still / 3600
    assert d["gz"][turning].mean() == pytest.approx(expect, abs=3e-4)
    assert samplefile.layout_and_count(path)[0] is samplefile.V2
