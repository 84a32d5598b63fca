"""The quantised-output check (reports/analysis/sigma/quantised.py) on windows too long to hold: it
reads them in blocks and gives back the sample file's pages as it goes, so a run of hour-long dwells
leaves none of its windows resident; and what it finds is what the windows read whole give."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tiltlab.engine.lang.signals import AXES
from tiltlab.engine.model.statistics.rounding import rounding_bound
from tiltlab.reports.analysis.samples import REC_NAME, load_samples, write_rec
from tiltlab.reports.analysis.sigma import quantised
from tiltlab.reports.analysis.sigma.quantised import grid_step, quant_check

RATE = 200.0


def _run(tmp_path, n: int, accel) -> object:
    write_rec(tmp_path, np.arange(n), np.arange(n) / RATE, accel, np.full(n, 25.0))
    return load_samples(tmp_path)


def _measurements(windows: int, rows: int, axes=("x",)):
    """Plain windows of `rows` samples one after the other, before and after per measurement."""
    ms, t = [], 0.0
    for _ in range(windows // 2):
        pair = []
        for _ in range(2):
            pair.append(SimpleNamespace(t0=t, t1=t + (rows - 1) / RATE, n=rows))
            t += rows / RATE
        ms.append(SimpleNamespace(planned=SimpleNamespace(axes=list(axes)), before=pair[0], after=pair[1], back=None))
    return ms


def _whole(measurements, samples, axis, model=None, rate=None):
    """The check with each window read whole: the same arithmetic the blocks must reproduce."""
    col = AXES.index(axis)
    per_window, values, var = [], [], []
    for m in measurements:
        for w in (m.before, m.after, m.back):
            if w is None or w.n < 3 or len(per_window) >= quantised.WINDOWS_LOOKED_AT:
                continue
            x = np.asarray(samples.accel[samples.window(w.t0, w.t1), col], dtype=np.float64)
            u = np.unique(x)
            per_window.append(u.size)
            values.append(u)
            var.append(float(x.var()))
    levels = float(np.median(per_window))
    if levels > quantised.FEW_LEVELS:
        return (None, levels, None, None)
    q = grid_step(np.unique(np.concatenate(values)))
    if q is None:
        return (None, levels, None, None)
    noise = model.density * np.sqrt(rate / 2.0) if model is not None else np.sqrt(max(float(np.median(var)) - q * q / 12.0, 0.0))
    return (q, levels, float(noise), rounding_bound(q, float(noise)))


def _resident_kb(path: Path) -> int:
    """Resident kB of this process's mappings of `path` (/proc/self/smaps)."""
    total, inside = 0, False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        head = line.split()
        if head and "-" in head[0] and len(head) >= 5 and not head[0].endswith(":"):
            inside = len(head) >= 6 and head[-1] == str(path)
        elif inside and line.startswith("Rss:"):
            total += int(head[1])
    return total


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc/self/smaps")
@pytest.mark.parametrize("quantised_output", [False, True])
def test_long_windows_leave_no_pages_of_the_sample_file_resident(tmp_path, monkeypatch, quantised_output):
    # 8 windows of 300,000 samples: 115 MB of records; read whole they all stayed resident
    monkeypatch.setattr(quantised, "BLOCK_ROWS", 1 << 14)
    rows, windows = 300_000, 8
    n = rows * windows
    rng = np.random.default_rng(4)
    accel = np.tile([0.001, 0.002, -1.0], (n, 1)) + 2e-6 * rng.normal(size=(n, 3))
    if quantised_output:
        accel = np.round(accel / 5e-6) * 5e-6
    s = _run(tmp_path, n, accel)
    path = (tmp_path / REC_NAME).resolve()
    ms = _measurements(windows, rows)
    c = quant_check(ms, s, "x", None, RATE)
    assert c.quantised == quantised_output
    assert _resident_kb(path) < 4096, f"{_resident_kb(path)} kB of {path.stat().st_size // 1024} kB resident"


@pytest.mark.parametrize("seed, lsb, rows, windows, block", [
    (0, 0.0, 5000, 8, 1 << 10), (1, 5e-6, 5000, 8, 1 << 10), (2, 5e-6, 777, 10, 64), (3, 1e-6, 3000, 4, 1 << 16),
    (4, 2e-5, 1025, 8, 256), (5, 5e-6, 2, 6, 64)])
@pytest.mark.parametrize("density", [None, 2e-6])
def test_the_check_in_blocks_is_the_check_of_whole_windows(tmp_path, monkeypatch, seed, lsb, rows, windows, block,
                                                           density):
    monkeypatch.setattr(quantised, "BLOCK_ROWS", block)
    n = rows * windows
    rng = np.random.default_rng(seed)
    accel = np.tile([0.001, 0.002, -1.0], (n, 1)) + 2e-6 * rng.normal(size=(n, 3))
    if lsb:
        accel = np.round(accel / lsb) * lsb
    s = _run(tmp_path, n, accel)
    ms = _measurements(windows, rows, axes=("x", "y"))
    model = None if density is None else SimpleNamespace(density=density)
    for axis in ("x", "y", "z"):
        c = quant_check(ms if axis != "z" else [], s, axis, model, RATE)
        if axis == "z" or rows < 3:
            assert (c.lsb_g, c.levels) == (None, 0.0)
            continue
        assert (c.lsb_g, c.levels, c.noise_g, c.bias_g) == _whole(ms, s, axis, model, RATE)


def test_a_window_whose_span_holds_no_sample_counts_no_level(tmp_path):
    # a journal's window outside the sample file (a file cut short): no level, not an IndexError
    s = _run(tmp_path, 3000, np.tile([0.001, 0.002, -1.0], (3000, 1)))
    far = SimpleNamespace(t0=1e6, t1=1e6 + 10.0, n=2000)
    m = SimpleNamespace(planned=SimpleNamespace(axes=["x"]), before=far, after=far, back=None)
    c = quant_check([m], s, "x", None, RATE)
    assert (c.lsb_g, c.levels) == (None, 0.0)
