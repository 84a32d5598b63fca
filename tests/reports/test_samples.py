"""reports/analysis/samples.py: a run's samples.rec memory-mapped whole pickles as the file it maps (how the
figure worker gets a run's samples), and comes back with every record equal; anything else pickles by
value; a file that changed since refuses to load."""

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.record import sample_file as samplefile
from tiltlab.reports.analysis.samples import Samples, SamplesError, load_samples

finite = st.floats(-1e3, 1e3, allow_nan=False)


def _write(path, rows):
    n = len(rows)
    seq = np.arange(n, dtype=np.int64)
    t = np.array([r[0] for r in rows], float) if n else np.empty(0)
    accel = np.array([r[1:4] for r in rows], float).reshape(n, 3)
    temp = np.array([r[4] for r in rows], float) if n else np.empty(0)
    path.write_bytes(samplefile.HEADER + samplefile.pack(seq, np.sort(t), accel, temp))


def _same(a: Samples, b: Samples) -> bool:
    return (all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("seq", "t", "accel", "temp"))
            and a.source == b.source and a.notes == b.notes)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(finite, finite, finite, finite, finite), min_size=1, max_size=300),
       st.lists(st.sampled_from(["a note", "é"]), max_size=2))
def test_a_mapped_samples_rec_pickles_as_its_file_and_loads_equal(tmp_path_factory, rows, notes):
    run = tmp_path_factory.mktemp("run")
    _write(run / samplefile.NAME, rows)
    s = load_samples(run)
    s.notes = list(notes)
    data = pickle.dumps(s, protocol=pickle.HIGHEST_PROTOCOL)
    assert len(data) < 1000  # the path, not 48 bytes a record
    back = pickle.loads(data)
    assert isinstance(back.t.base, np.memmap) and _same(back, s)


def test_samples_that_are_not_one_whole_mapping_pickle_by_value(tmp_path):
    _write(tmp_path / samplefile.NAME, [(float(i), 0.1, 0.2, 0.3, 25.0) for i in range(500)])
    s = load_samples(tmp_path)
    copied = Samples(s.seq, s.t.copy(), s.accel, s.temp, s.source, [])  # one array not the file's
    m = np.array([[i, i * 0.01, 0.1, 0.2, 0.3, 25.0] for i in range(500)], float)
    for other in (copied, Samples.from_matrix(m, "samples.csv"), Samples.empty("none")):
        data = pickle.dumps(other, protocol=pickle.HIGHEST_PROTOCOL)
        assert _same(pickle.loads(data), other)
    assert len(pickle.dumps(copied)) > 500 * 8  # by value


def test_a_file_that_changed_after_pickling_refuses_to_load(tmp_path):
    _write(tmp_path / samplefile.NAME, [(float(i), 0.1, 0.2, 0.3, 25.0) for i in range(50)])
    data = pickle.dumps(load_samples(tmp_path))
    with open(tmp_path / samplefile.NAME, "ab") as f:  # a run resumed meanwhile appends
        f.write(samplefile.pack(np.array([50]), np.array([50.0]), np.zeros((1, 3)), np.array([25.0])))
    with pytest.raises(SamplesError, match="changed since it was read"):
        pickle.loads(data)
