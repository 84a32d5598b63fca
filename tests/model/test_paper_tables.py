"""Every entry of the paper's Tables 1 and 2, recomputed from the exact model (eq. (7)–(9)).

The paper (Zhang et al., IEEE Access 2020, DOI 10.1109/ACCESS.2020.2979757) prints five significant
figures. An entry matches when the model is within half a unit of the fifth figure of the printed
value. The entries that do not are listed in ERRATA with the printed and the recomputed value; the
tolerance is the same for them, and the test fails if an erratum starts matching or another entry
stops matching. docs/paper-notes.md lists the same table.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from paper_naming import paper_text_geometry

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.gimbal import PAPER_GEOMETRY

TABLES = json.loads((Path(__file__).parents[1] / "data" / "paper_tables.json").read_text())
STEP = 2 * math.pi / 180 / 3600  # Δα = Δβ = 2″
AXIS = {"g_xA": 0, "g_yA": 1, "g_zA": 2}

# (table, serial, column): (printed, recomputed to five figures)
ERRATA = {
    ("table1_xy_simulation", 2, "g_xA"): (-9.5121e-07, -9.5077e-07),
    ("table1_xy_simulation", 7, "g_xA"): (9.4138e-07, 9.4183e-07),
}


def entries():
    for table in ("table1_xy_simulation", "table2_z_simulation"):
        cols = TABLES[table]["columns"]
        for row in TABLES[table]["rows"]:
            rec = dict(zip(cols, row))
            for col in cols[3:]:
                yield table, rec["serial"], col, rec["alpha_rad"], rec["beta_rad"], rec[col]


ENTRIES = list(entries())


def half_unit(printed: float) -> float:
    """Half a unit of the fifth significant figure."""
    return 0.5 * 10 ** (math.floor(math.log10(abs(printed))) - 4)


def recomputed(geom, alpha, beta, col):
    pose = model.pose_vector(outer=0.0, middle=alpha, inner=beta)  # γ = 0, eq. (1) naming
    move = model.pose_vector(middle=STEP, inner=STEP)
    return float(model.increment(geom, pose, move)[AXIS[col]])


def test_all_thirty_entries_are_covered():
    assert len(ENTRIES) == 30


@pytest.mark.parametrize("table,serial,col,alpha,beta,printed", ENTRIES,
                         ids=[f"{t[:6]}-{s}-{c}" for t, s, c, *_ in ENTRIES])
def test_entry(table, serial, col, alpha, beta, printed):
    value = recomputed(PAPER_GEOMETRY, alpha, beta, col)
    key = (table, serial, col)
    if key in ERRATA:
        listed_printed, listed_value = ERRATA[key]
        assert printed == listed_printed
        assert abs(value - printed) > half_unit(printed), "a listed erratum now matches: remove it from ERRATA"
        assert abs(value - listed_value) <= half_unit(listed_value)
    else:
        assert abs(value - printed) <= half_unit(printed)


def test_tables_follow_the_exact_expression_not_the_linearised_one():
    # The linear forms (10)–(12) differ from (7)–(9) by ~1e-10 g, visible in the fifth figure: they
    # match none of the printed entries, so the paper computed its tables from the exact increments.
    move = model.pose_vector(middle=STEP, inner=STEP)
    linear_matches = 0
    for _, _, col, alpha, beta, printed in ENTRIES:
        lin = model.linear_increment(PAPER_GEOMETRY, model.pose_vector(middle=alpha, inner=beta), move)[AXIS[col]]
        linear_matches += abs(lin - printed) <= half_unit(printed)
    assert linear_matches == 0


def test_tables_need_the_gravity_vector_sign_convention():
    sf = model.Geometry.from_names({"outer": "z", "middle": "x", "inner": "y"}, "specific-force")
    assert all(abs(recomputed(sf, a, b, c) - p) > half_unit(p) for _, _, c, a, b, p in ENTRIES)


def test_tables_do_not_follow_from_the_text_naming():
    # Erratum 7: read with the text's naming (α = inner about x, β = middle about y) none of the 20
    # entries of Table 1 reproduces (its x increments become g·Δθ ≈ 9.7e-6 g, ten times the bound).
    # Table 2 does, but only because g_zA = −g cos α cos β is symmetric in α and β.
    text = paper_text_geometry()
    matches = {"table1_xy_simulation": 0, "table2_z_simulation": 0}
    for table, _, col, alpha, beta, printed in ENTRIES:
        pose = model.pose_vector(inner=alpha, middle=beta)
        value = float(model.increment(text, pose, model.pose_vector(middle=STEP, inner=STEP))[AXIS[col]])
        matches[table] += abs(value - printed) <= half_unit(printed)
        if table == "table1_xy_simulation" and col == "g_xA":
            assert abs(value) > 9e-6
    assert matches == {"table1_xy_simulation": 0, "table2_z_simulation": 10}


def test_table2_is_the_z_table():
    # Erratum 5: its title repeats "x-axis and y-axis"; its column is g_zA and its poses sit in (18).
    assert TABLES["table2_z_simulation"]["columns"][3] == "g_zA"
    for row in TABLES["table2_z_simulation"]["rows"]:
        assert abs(row[1] + row[2]) <= 0.102 + 1e-12


def test_eq9_needs_the_factor_g():
    # Erratum 2: eq. (9) lacks g. With a local g other than 1 g only g·(...) scales like Table 2.
    local = 9.7936 / 9.80665
    geom = model.Geometry.from_names({"outer": "z", "middle": "x", "inner": "y"}, "gravity-vector", local)
    alpha, beta = 0.1, 0.002
    without_g = -math.cos(beta + STEP) * math.cos(alpha + STEP) + math.cos(beta) * math.cos(alpha)
    assert recomputed(geom, alpha, beta, "g_zA") == pytest.approx(local * without_g, rel=1e-6)
    assert recomputed(geom, alpha, beta, "g_zA") != pytest.approx(without_g, rel=1e-4)


def test_table_poses_lie_inside_the_exact_effective_region():
    # The paper's claim for Tables 1 and 2: every |g| < 1e-6 g (true also for the two errata).
    for _, _, col, alpha, beta, printed in ENTRIES:
        assert abs(recomputed(PAPER_GEOMETRY, alpha, beta, col)) < 1e-6
        assert abs(printed) < 1e-6


def test_eq14_to_16_bound_cosines_not_angles():
    # Erratum 3: "|β+α| <= arccos(0.1)" read literally admits α+β = 0, where |dg_x| = g·Δθ ≈ 9.7e-6 g.
    inc = model.increment(PAPER_GEOMETRY, model.pose_vector(middle=0.0, inner=0.0),
                          model.pose_vector(middle=STEP, inner=STEP))
    assert abs(inc[0]) > 9e-6
    # what holds at the printed edge α+β = arccos(0.1) is |cos(α+β)| = 0.1, i.e. |dg_x| = 0.1·g·Δθ
    edge = model.increment(PAPER_GEOMETRY, model.pose_vector(middle=math.acos(0.1), inner=0.0),
                           model.pose_vector(middle=STEP, inner=STEP))
    assert abs(edge[0]) == pytest.approx(0.1 * STEP, rel=1e-4)


def test_erratum_rows_share_a_pose_sum_with_rows_that_match():
    # Row 2 has α+β = 1.669 like rows 1 and 5, whose printed g_xA = -9.5077e-7 is what row 2 should be
    # (g_xA depends on α+β only, to first order, with Δα = Δβ).
    rows = {r[0]: r for r in TABLES["table1_xy_simulation"]["rows"]}
    assert rows[2][1] + rows[2][2] == pytest.approx(rows[1][1] + rows[1][2])
    assert rows[1][3] == rows[5][3] == ERRATA[("table1_xy_simulation", 2, "g_xA")][1]
    assert np.isclose(rows[2][3], -9.5121e-07)


def test_experiment_poses_give_the_measured_axes_almost_nothing():
    # Tables 3 (x, y) and 4 (z): at the experiments' poses the model's increments on the measured axes
    # are at most ~1e-8 g, a thousandth of the printed ~1e-5 g differences.
    move = model.pose_vector(middle=STEP, inner=STEP)
    for table, axes, diffs in (("table3_xy_experiment", (0, 1), ("gx_diff", "gy_diff")),
                               ("table4_z_experiment", (2,), ("gz_diff",))):
        cols = TABLES[table]["columns"]
        for row in TABLES[table]["rows"]:
            rec = dict(zip(cols, row))
            inc = model.increment(PAPER_GEOMETRY, model.pose_vector(middle=rec["alpha_rad"], inner=rec["beta_rad"]), move)
            for a, d in zip(axes, diffs):
                assert abs(inc[a]) < 1e-8
                assert abs(rec[d]) >= 9e-6
