"""The χ² upper tail written with math alone (engine/model/statistics/chi2.py), held to scipy's."""

import math
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.model.statistics.chi2 import chi2_isf, chi2_sf
from tiltlab.engine.model.statistics.scatter_test import rejection_nodes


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


@pytest.mark.parametrize("dof", [1, 2, 3, 8, 40, 400])
@pytest.mark.parametrize("p", [0.5, 0.01, 1e-6])
def test_the_chi2_quantile_is_scipys(dof, p):
    from scipy.stats import chi2

    assert chi2_isf(p, dof) == pytest.approx(float(chi2.isf(p, dof)), rel=1e-9)


def test_the_rejected_tail_is_the_law_of_x_beyond_the_reject_level():
    """rejection_nodes: weights summing to the level, every ρ² = X/ν beyond the rejection bound, their
    mean that of χ²_ν's tail (E[X | X > c] = ν + 2·c·f(c)/(level), f the χ²_ν density, for ν = 2: c + 2)."""
    nodes = rejection_nodes(2, 0.01)
    c = chi2_isf(0.01, 2)
    assert math.isclose(sum(w for w, _ in nodes), 0.01, rel_tol=1e-12)
    assert all(2 * rho * rho > c for _, rho in nodes)
    mean_x = sum(w * 2 * rho * rho for w, rho in nodes) / 0.01
    assert mean_x == pytest.approx(c + 2.0, rel=0.01)
