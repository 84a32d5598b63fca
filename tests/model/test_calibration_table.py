"""The table's tilt and non-orthogonality fitted with the unit's errors (engine/model/calibration_table.py):
on means drawn from the exact chain of a table with known errors, a scheme that identifies them recovers
the unit's and the table's errors within 4σ over seeds, and a scheme that does not is known to alias
before any data, naming both parameters and the positions that would separate them."""

import math
from dataclasses import replace

import numpy as np
import pytest

from tiltlab.engine.model import calibration_fit as cal
from tiltlab.engine.model import calibration_table as ct
from tiltlab.engine.model import orientation_schemes as schemes
from tiltlab.engine.model.gimbal import Geometry, reading
from tiltlab.engine.model.station import load_station
from tiltlab.engine.model.table_errors.model import TableErrors

PAPER = load_station("procedures/stations/paper.yaml")
GEOM = PAPER.geometry  # the paper chain: outer about z, middle about x, inner about y
ARCSEC = math.pi / 180 / 3600
SIGMA = cal.mean_sigma(2e-6, 200.0, 60 * 200 + 1)
ALL = cal.GROUPS + ct.TABLE_GROUPS

TRUE_BIAS = np.array([35e-6, -22e-6, 48e-6])
TRUE_SCALE = np.array([320e-6, -180e-6, 260e-6])
TRUE_MIS = np.array([[0, 8, -5], [4, 0, 6], [-7, 3, 0]]) * ARCSEC
TRUE_K2 = np.array([25e-6, -15e-6, 40e-6])
TRUE_TILT = (20 * ARCSEC, -10 * ARCSEC)
TRUE_NON = (15 * ARCSEC, -8 * ARCSEC)


def tumble_poses(count=24, geom=GEOM):
    out, near = [], None
    for d in schemes.tumble_directions(count):
        near = schemes.solve_up(geom, d, near=near)
        out.append(near)
    return np.array(out)


def turned(poses, frame, deg):
    q = np.array(poses, dtype=float)
    q[:, frame] += math.radians(deg)
    return q


IDENTIFYING = np.vstack([tumble_poses(), turned(tumble_poses(), 0, 90)])  # the tumble, and again with outer at 90°


def true_means(poses, tilt=TRUE_TILT, non=TRUE_NON):
    a = reading(replace(GEOM, errors=TableErrors(tilt_rad=tilt, non_orthogonality_rad=non)), poses)
    k1 = np.diag(1 + TRUE_SCALE) @ (np.eye(3) + TRUE_MIS)
    return TRUE_BIAS + a @ k1.T + TRUE_K2 * a ** 2


def flat(f: cal.Fit):
    v, s = f.values_json(), f.sigma
    keys = [(g, k) for g in ("bias_g", "scale_factor", "misalignment_rad", "k2_per_g") for k in v[g]]
    t = f.table
    tkeys = [(g, k) for g in ("tilt_rad", "non_orthogonality_rad") for k in t[g]]
    return (np.array([v[g][k] for g, k in keys] + [t[g][k] for g, k in tkeys]),
            np.array([s[g][k] for g, k in keys] + [t["sigma"][g][k] for g, k in tkeys], dtype=float))


TRUTH = np.concatenate([TRUE_BIAS, TRUE_SCALE, [TRUE_MIS[0, 1], TRUE_MIS[0, 2], TRUE_MIS[1, 0], TRUE_MIS[1, 2],
                                                TRUE_MIS[2, 0], TRUE_MIS[2, 1]], TRUE_K2, TRUE_TILT, TRUE_NON])


def test_noise_free_means_of_a_table_with_errors_give_back_both_exactly():
    f = ct.fit_with_table(GEOM, IDENTIFYING, true_means(IDENTIFYING), SIGMA, ALL)
    est, _ = flat(f)
    assert est == pytest.approx(TRUTH, abs=1e-12)
    assert f.chi2 < 1e-6 and f.dof == 3 * 48 - 19 and f.table["aliases"] == []
    assert f.table["rank"] == f.table["parameters"] == 19


def test_the_joint_fit_recovers_the_units_and_the_tables_errors_within_4_sigma_over_20_seeds():
    rng = np.random.default_rng(7)
    y0 = true_means(IDENTIFYING)
    z = []
    for _ in range(20):
        f = ct.fit_with_table(GEOM, IDENTIFYING, y0 + SIGMA * rng.standard_normal(y0.shape), SIGMA, ALL)
        est, sig = flat(f)
        z.append((est - TRUTH) / sig)
    z = np.array(z)
    assert np.max(np.abs(z)) < 4.0, np.abs(z).max(axis=0)
    # the σ is the spread: the z of all 19 parameters over 20 seeds have unit rms (380 values: ±15 %)
    assert 0.85 < math.sqrt(np.mean(z ** 2)) < 1.15


def test_without_the_table_terms_the_same_means_are_rejected_by_chi2():
    y = true_means(IDENTIFYING)
    plain = cal.fit(reading(GEOM, IDENTIFYING), y, SIGMA)
    assert plain.p_value < 1e-3
    joint = ct.fit_with_table(GEOM, IDENTIFYING, y, SIGMA, ALL)
    assert joint.chi2 < 1e-6


def test_the_tumble_alone_cannot_separate_the_tilt_from_the_outer_middle_non_orthogonality():
    """The paper chain's tumble never turns the outer frame (about the vertical), so a tilt about y and
    the outer-middle non-orthogonality (about y after the outer frame) turn gravity the same way."""
    idf = ct.identify_with_table(GEOM, tumble_poses(), SIGMA, ALL)
    assert idf.rank == 18 and idf.parameters == 19
    pairs = {(a.first, a.second) for a in idf.aliases}
    assert ("tilt_rad.y", "non_orthogonality_rad.outer_middle") in pairs
    (alias,) = [a for a in idf.aliases if a.second == "non_orthogonality_rad.outer_middle"]
    assert alias.correlation is None  # exact: a null-space direction
    assert "outer frame turned 90°" in alias.separated_by
    with pytest.raises(ValueError, match="tilt_rad.y.*non_orthogonality_rad.outer_middle"):
        ct.fit_with_table(GEOM, tumble_poses(), true_means(tumble_poses()), SIGMA, ALL)
    # the tumble and its outer-turned twin identify all 19
    both = ct.identify_with_table(GEOM, IDENTIFYING, SIGMA, ALL)
    assert both.rank == 19 and both.aliases == ()
    assert both.sigma["tilt_rad"]["y"] > 0 and both.sigma["non_orthogonality_rad"]["middle_inner"] > 0


def test_a_tilt_about_the_only_turning_axis_aliases_with_the_misalignment():
    """Turning the inner frame alone (about y), a tilt about y is a constant rotation of the input about
    the body's y: the misalignment holds the same."""
    poses = np.array([[0.0, 0.0, 2 * math.pi * k / 8] for k in range(8)])
    idf = ct.identify_with_table(GEOM, poses, SIGMA, ("bias", "scale_factor", "misalignment", "table_tilt"))
    partners = {a.second for a in idf.aliases if a.first == "tilt_rad.y"}
    assert partners and all(p.startswith("misalignment_rad.") for p in partners), idf.aliases


def test_a_small_turn_of_the_outer_frame_separates_them_only_barely_and_says_so():
    poses = np.vstack([tumble_poses(), turned(tumble_poses(), 0, 2)])
    idf = ct.identify_with_table(GEOM, poses, SIGMA, ALL)
    assert idf.rank == 19
    (alias,) = [a for a in idf.aliases if a.second == "non_orthogonality_rad.outer_middle"]
    assert alias.first == "tilt_rad.y" and abs(alias.correlation) > ct.ALIAS_CORRELATION


def test_a_non_orthogonality_between_frames_about_one_axis_is_no_parameter():
    geom = Geometry.from_names({"outer": "z", "middle": "z", "inner": "y"}, "specific-force")
    names = [p.name for p in ct.table_parameters(geom, ALL)]
    assert names == ["tilt_rad.x", "tilt_rad.y", "non_orthogonality_rad.middle_inner"]


def test_the_declared_table_is_where_the_fit_starts_and_other_terms_stay_as_declared():
    declared = TableErrors(tilt_rad=(5 * ARCSEC, 0.0), angle_error=((), (), ()))
    geom = replace(GEOM, errors=declared)
    f = ct.fit_with_table(geom, IDENTIFYING, true_means(IDENTIFYING), SIGMA, ALL)
    est, _ = flat(f)
    assert est == pytest.approx(TRUTH, abs=1e-12)


def test_without_table_groups_it_is_the_plain_fit():
    a = reading(GEOM, IDENTIFYING)
    y = true_means(IDENTIFYING, (0.0, 0.0), (0.0, 0.0)) + 1e-7 * np.sin(np.arange(48))[:, None]
    plain = cal.fit(a, y, SIGMA)
    joint = ct.fit_with_table(GEOM, IDENTIFYING, y, SIGMA, cal.GROUPS)
    assert joint.table is None and joint.chi2 == pytest.approx(plain.chi2)
    for group, values in plain.values_json().items():
        assert joint.values_json()[group] == pytest.approx(values, rel=1e-9, abs=1e-15)
