"""The χ² upper tail written with math alone (engine/model/statistics/chi2.py), held to scipy's."""

import math
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.model.statistics.chi2 import chi2_sf


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 4000), st.floats(0.0, 20.0), st.floats(-1.0, 1.0))
def test_the_chi2_tail_is_scipys_without_scipy(dof, spread, where):
    """The fit's χ² tail is written with math alone (the model imports no scipy); it is the
    regularized upper incomplete gamma of scipy to a few ulps of the sum, from the bulk of the
    distribution out to tails far below any rejection level."""
    from scipy.special import gammaincc

    x = max(0.0, dof + where * spread * math.sqrt(2.0 * dof) + where * spread ** 2 * 4)
    ref = float(gammaincc(dof / 2.0, x / 2.0))
    got = chi2_sf(x, dof)
    if ref > 1e-280:
        assert got == pytest.approx(ref, rel=1e-10, abs=0.0)
    else:
        assert got < 1e-270


def test_the_chi2_tail_at_its_edges():
    assert chi2_sf(0.0, 3) == 1.0
    assert chi2_sf(2.0, 2) == pytest.approx(math.exp(-1.0), rel=1e-15)
    assert math.isnan(chi2_sf(1.0, 0)) and math.isnan(chi2_sf(math.inf, 3))


def test_neither_the_fit_nor_the_test_of_sigma_imports_scipy():
    code = ("import sys, numpy as np\n"
            "from tiltlab.engine.model import calibration_fit as cal\n"
            "from tiltlab.reports.analysis.sigma import repeats\n"
            "cal.fit, repeats.scatter_check\n"
            "print('scipy' in sys.modules)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.strip() == "False"
