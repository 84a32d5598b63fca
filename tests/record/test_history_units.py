"""The run history of a station with several units: a row per unit, found by its serial, with its own
bracket per axis (docs/history.md)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from tiltlab.engine.app import session
from tiltlab.engine.record import history as hist

sys.path.insert(0, str(Path(__file__).parents[1] / "reports"))
from test_units_truth import procedure  # (the two-unit staircase)


def test_each_unit_has_its_own_row_with_its_own_bracket(tmp_path, monkeypatch):
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    db = str(tmp_path / "index.sqlite")
    idx = hist.Indexer(db)
    res = session.start(str(procedure(tmp_path)), out=tmp_path / "runs", observer=idx, seed=1)
    idx.finish(res.run_dir)
    assert idx.close(30) and not idx.failed
    result = json.loads((Path(res.run_dir) / "result.json").read_text())
    with hist.History(db) as h:
        rows = h.runs()
        assert sorted(r.unit for r in rows) == ["SN-L1", "SN-R2"]
        assert len({r.run_key for r in rows}) == 2 and {r.run_dir for r in rows} == {str(Path(res.run_dir).resolve())}
        (right,) = h.runs(unit="SN-R2")
        (y,) = right.axes
        assert (y.lower_g, y.upper_g) == (result["duts"]["right"]["resolution"]["y"]["lower_g"],
                                          result["duts"]["right"]["resolution"]["y"]["upper_g"])
        assert y.upper_g == pytest.approx(8e-6, rel=1e-3)
        (left,) = h.runs(unit="SN-L1")
        assert left.axes[0].upper_g == pytest.approx(14e-6, rel=1e-3)
    fresh = str(tmp_path / "fresh.sqlite")
    with hist.History(fresh) as h:  # a rebuild from the folder gives the same rows
        assert len(h.rebuild(tmp_path / "runs")) == 2
        assert sorted(r.unit for r in h.runs()) == ["SN-L1", "SN-R2"]
