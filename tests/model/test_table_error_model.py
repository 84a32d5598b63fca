"""The table's own errors in the model (engine/model/table_errors/model.py, gimbal.py): composed exactly as
docs/model.md writes the chain, zero errors the ideal chain bit for bit, and the station's
`table.errors` read with file:line:col diagnostics."""

import math

import numpy as np
import pytest

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.station import parse_station
from tiltlab.engine.model.table_errors.model import Harmonic, TableErrors

AS = math.pi / 180 / 3600
CHAINS = [({"outer": "+z", "middle": "+x", "inner": "+y"}, "gravity-vector"),
          ({"outer": "-z", "middle": "+y", "inner": "-x"}, "specific-force"),
          ({"outer": "+x", "middle": "-z", "inner": "+y"}, "specific-force")]


def errors(rng) -> TableErrors:
    def h(order):
        return Harmonic(order, rng.normal(0, 3 * AS), rng.normal(0, 3 * AS), 0.5 * AS)
    return TableErrors(step_repeatability_rad=(0.1 * AS,) * 3, tilt_rad=tuple(rng.normal(0, 30 * AS, 2)),
                       tilt_u_rad=5 * AS, non_orthogonality_rad=tuple(rng.normal(0, 20 * AS, 2)),
                       non_orthogonality_u_rad=5 * AS,
                       angle_error=((h(1),), (h(1), h(4)), (h(2), h(360))))


def with_errors(geom, e):
    return model.Geometry(geom.axes, geom.signs, geom.mounting, geom.f_n, e)


def reference_reading(geom, e, pose):
    """The chain of docs/model.md written out in long double, independently of gimbal.py:
    M · R_i(ai) · N_mi · R_m(am) · N_om · R_o(ao) · R_x(tx) · R_y(ty) · f_n, a_k = s_k (θ_k + e_k(θ_k))."""
    ld = np.longdouble

    def rot(axis, a):
        c, s = np.cos(ld(a)), np.sin(ld(a))
        m = np.eye(3, dtype=ld)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]  # passive: +s above the diagonal in (i, j)
        m[i, i], m[i, j], m[j, i], m[j, j] = c, s, -s, c
        return m

    def err(k, th):
        th = ld(th)
        return sum((ld(h.sin_rad) * np.sin(h.order * th) + ld(h.cos_rad) * np.cos(h.order * th)
                    for h in e.angle_error[k]), ld(0))

    a = [geom.signs[k] * (ld(pose[k]) + err(k, pose[k])) for k in range(3)]
    n = [rot(3 - geom.axes[k] - geom.axes[k + 1], e.non_orthogonality_rad[k]) for k in range(2)]
    c = (geom.mounting.astype(ld) @ rot(geom.axes[2], a[2]) @ n[1] @ rot(geom.axes[1], a[1]) @ n[0]
         @ rot(geom.axes[0], a[0]) @ rot(0, e.tilt_rad[0]) @ rot(1, e.tilt_rad[1]))
    return c @ geom.f_n.astype(ld)


@pytest.mark.parametrize("chain, output", CHAINS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_increment_on_a_table_with_errors_is_the_chain_of_docs_model(chain, output, seed):
    rng = np.random.default_rng(seed)
    geom = model.Geometry.from_names(chain, output, local_g=0.9993)
    e = errors(rng)
    g = with_errors(geom, e)
    for _ in range(20):
        pose = rng.uniform(-math.pi, math.pi, 3)
        move = rng.choice([2 * AS, -10 * AS, 1e-3]) * (rng.uniform(size=3) < 0.6)
        want = reference_reading(geom, e, pose + move) - reference_reading(geom, e, pose)
        got = model.increment(g, pose, move)
        assert np.abs(got - want.astype(float)).max() < 1e-15  # g: far inside the 1e-12 g of the ideal chain
        assert np.abs(model.reading(g, pose) - reference_reading(geom, e, pose).astype(float)).max() < 1e-15


def test_zero_errors_are_the_ideal_chain_bit_for_bit():
    rng = np.random.default_rng(5)
    geom = model.Geometry.from_names({"outer": "+z", "middle": "+x", "inner": "+y"}, "gravity-vector")
    poses = rng.uniform(-3, 3, (50, 3))
    moves = rng.uniform(-1e-5, 1e-5, (50, 3))
    # nothing at all, and uncertainties without values: the model takes the ideal path
    for e in (TableErrors(), TableErrors(step_repeatability_rad=(AS,) * 3, tilt_u_rad=AS, local_g_u=1e-6,
                                          angle_error=((Harmonic(1, 0.0, 0.0, AS),), (), ()))):
        g = with_errors(geom, e)
        assert np.array_equal(model.increment(g, poses, moves), model.increment(geom, poses, moves))
        assert np.array_equal(model.reading(g, poses), model.reading(geom, poses))
        assert np.array_equal(model.jacobian(g, poses), model.jacobian(geom, poses))


def test_the_jacobian_with_errors_is_the_derivative_of_the_reading():
    rng = np.random.default_rng(3)
    geom = model.Geometry.from_names({"outer": "+z", "middle": "-x", "inner": "+y"})
    g = with_errors(geom, errors(rng))
    pose = rng.uniform(-3, 3, (10, 3))
    h = 1e-6
    num = np.stack([(model.reading(g, pose + h * np.eye(3)[k]) - model.reading(g, pose - h * np.eye(3)[k])) / (2 * h)
                    for k in range(3)], axis=-1)
    assert np.abs(model.jacobian(g, pose) - num).max() < 1e-9
    assert np.abs(model.jacobian(g, pose) - model.jacobian(geom, pose)).max() > 1e-6  # the errors are in it


def test_a_step_offset_by_the_repeatabilitys_draws_is_the_increment_between_the_true_poses():
    geom = model.Geometry.from_names({"outer": "+z", "middle": "+x", "inner": "+y"}, "gravity-vector")
    e = TableErrors(tilt_rad=(10 * AS, 0.0))
    g = with_errors(geom, e)
    pose, move = np.array([0.1, 0.4, -0.2]), np.array([0.0, 2 * AS, 0.0])
    eb, ea = np.array([0.0, 0.3 * AS, 0.1 * AS]), np.array([0.0, -0.2 * AS, 0.1 * AS])
    want = reference_reading(geom, e, pose + move + ea) - reference_reading(geom, e, pose + eb)
    assert np.abs(model.increment_true(g, pose, move, eb, ea) - want.astype(float)).max() < 1e-15


STATION = """\
tiltlab: 1
station: t
table:
  frames:
    outer:  {axis: z}
    middle: {axis: x}
    inner:  {axis: y}
  errors:
    step_repeatability: {middle: 0.05 arcsec}
    tilt: {x: 3 arcsec, y: -2 arcsec, u: 1 arcsec}
    non_orthogonality: {outer_middle: 5 arcsec, u: 2 arcsec}
    angle_error:
      inner: [{harmonic: 2, amplitude: 0.5 arcsec, phase: 90 deg, u: 0.1 arcsec}]
    local_g_uncertainty: 1 ug
imu:
  noise: {density: 2 ug/sqrt(Hz)}
"""


def test_table_errors_are_read_in_radians_with_their_uncertainties():
    e = parse_station(STATION, "s.yaml").table_errors
    assert e.step_repeatability_rad == (0.0, pytest.approx(0.05 * AS), 0.0)
    assert e.tilt_rad == (pytest.approx(3 * AS), pytest.approx(-2 * AS)) and e.tilt_u_rad == pytest.approx(AS)
    assert e.non_orthogonality_rad == (pytest.approx(5 * AS), 0.0) and e.non_orthogonality_u_rad == pytest.approx(2 * AS)
    (h,), = [hs for hs in e.angle_error if hs]
    assert h.order == 2 and h.sin_rad == pytest.approx(0.0, abs=1e-20) and h.cos_rad == pytest.approx(0.5 * AS)
    assert h.u_rad == pytest.approx(0.1 * AS) and e.local_g_u == pytest.approx(1e-6)
    assert parse_station(STATION, "s.yaml").geometry.errors == e


def test_a_station_without_table_errors_has_the_ideal_geometry():
    text = STATION.split("  errors:")[0] + "imu:\n  noise: {density: 2 ug/sqrt(Hz)}\n"
    st = parse_station(text, "s.yaml")
    assert st.table_errors is None and st.geometry.errors is None


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


@pytest.mark.parametrize("old, new, needle, code, message", [
    ("tilt: {x: 3 arcsec,", "tilt: {x: 2 deg,", "tilt:", "E206", "between -1 deg and 1 deg"),
    ("tilt: {x: 3 arcsec,", "tilt: {x: 3 arcsek,", "tilt:", "E203", "arcsek"),
    ("tilt: {x: 3 arcsec,", "tilt: {z: 3 arcsec,", "tilt:", "E201", "unknown key 'z'"),
    ("u: 2 arcsec}", "u: -2 arcsec}", "non_orthogonality:", "E206", "between 0 arcsec and 1 deg"),
    ("      inner: [", "      innr: [", "innr:", "E207", "unknown frame 'innr'"),
    ("[{harmonic: 2,", "[{harmonic: 0,", "harmonic: 0", "E206", "between 1 and 360"),
    ("phase: 90 deg, u: 0.1 arcsec}]", "phase: 90 deg, u: 0.1 arcsec}, {harmonic: 2, amplitude: 1 arcsec}]",
     "harmonic: 2", "E212", "harmonic 2 of the inner frame is listed twice"),
    ("      inner: [{harmonic: 2, amplitude: 0.5 arcsec, phase: 90 deg, u: 0.1 arcsec}]", "      inner: 0.5 arcsec",
     "inner: 0.5", "E204", "expected a list of harmonics"),
    ("local_g_uncertainty: 1 ug", "local_g_uncertainty: 1 g", "local_g_uncertainty", "E206", "between 0 g"),
    ("    middle: {axis: x}", "    middle: {axis: z}", "non_orthogonality:", "E212", "turn about the same axis"),
    ("    step_repeatability:", "    step_repeatabilty:", "step_repeatabilty", "E201", "unknown key"),
])
def test_bad_table_errors_point_at_the_place(old, new, needle, code, message):
    assert old in STATION, old
    text = STATION.replace(old, new, 1)
    with pytest.raises(DiagnosticError) as exc:
        parse_station(text, "s.yaml")
    (d,) = exc.value.diagnostics
    assert d.code == code and message in d.message, (d.code, d.message)
    assert d.file == "s.yaml" and d.line == line_of(text, needle) and d.column > 1
