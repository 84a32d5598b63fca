"""Effective-angle ranges solved on the exact increments, checked against the paper's closed forms."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from paper_naming import paper_text_geometry

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model import region
from tiltlab.engine.model.gimbal import PAPER_GEOMETRY, Geometry

ARCSEC = math.pi / 180 / 3600
STEP = 2 * ARCSEC
BOTH = model.pose_vector(middle=STEP, inner=STEP)  # Δα = Δβ = 2″, the paper's move
BOUND = 1e-6
K = BOUND / STEP  # 0.10313…

FAST = settings(max_examples=25, deadline=None)


def endpoints(intervals):
    return [e for iv in intervals for e in iv if iv != region.FULL_TURN]


def max_abs_increment(geom, pose, move, axes, frame, t):
    p = np.array(pose, dtype=float)
    p[model.FRAME_INDEX[frame]] = t
    inc = model.increment(geom, p, move)
    return max(abs(inc[model.AXIS_INDEX[a]]) for a in axes)


def test_k_is_0_10313_not_0_1():
    assert region.exact_k(1e-6, STEP) == pytest.approx(0.10313, abs=5e-6)
    assert round(region.exact_k(1e-6, STEP), 1) == region.PAPER_K


def test_y_range_matches_its_exact_closed_form():
    # Only the middle frame moves: Δf_y = −2 cos(α + Δ/2) sin(Δ/2); |Δf_y| = bound at
    # cos(α + Δ/2) = ±bound / (2 sin(Δ/2)). Exact, so the solver must hit it to 1e-9 rad.
    move = model.pose_vector(middle=STEP)
    got = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], move, "y", BOUND, "middle")
    c = math.acos(BOUND / (2 * math.sin(STEP / 2)))
    lo, hi = c - STEP / 2, math.pi - c - STEP / 2
    expected = sorted([(lo, hi), (lo - math.pi, hi - math.pi)])
    assert len(got) == 2
    assert np.allclose(np.array(got), np.array(expected), atol=1e-9, rtol=0)


def test_x_range_at_beta_zero_matches_its_exact_closed_form():
    # β = 0: Δf_x = sin Δ · cos(α + Δ) exactly; |Δf_x| = bound at cos(α + Δ) = ±bound / sin Δ.
    got = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, "x", BOUND, "middle")
    c = math.acos(BOUND / math.sin(STEP))
    expected = sorted([(c - STEP, math.pi - c - STEP), (c - STEP - math.pi, -c - STEP)])
    assert np.allclose(np.array(got), np.array(expected), atol=1e-9, rtol=0)


@pytest.mark.parametrize("axes,frame,other,form", [
    ("x", "middle", 0.0013, "cos_sum"), ("x", "inner", 1.57, "cos_sum"),
    ("y", "middle", 0.3, "cos_alpha"),
    ("z", "middle", 0.002, "sin_sum"), ("z", "inner", -0.04, "sin_sum"),
])
def test_solver_agrees_with_the_paper_closed_forms_to_first_order(axes, frame, other, form):
    # The paper's |cos(α+β)|, |cos α|, |sin(α+β)| <= k are linearised: they miss the exact edges by
    # O(Δθ) (the exact increment is centred at α + Δθ/2). The exact ratio k must be used, not 0.1.
    pose = model.pose_vector(middle=other) if frame == "inner" else model.pose_vector(inner=other)
    got = region.effective_intervals(PAPER_GEOMETRY, pose, BOTH, axes, BOUND, frame)
    closed = region.paper_intervals(region.closed_form_conditions(axes, K), frame, pose)
    assert len(got) == len(closed) == 2
    assert np.allclose(np.array(got), np.array(closed), atol=2 * STEP, rtol=0)
    rounded = region.paper_intervals(region.closed_form_conditions(axes, 0.1), frame, pose)
    assert not np.allclose(np.array(got), np.array(rounded), atol=2 * STEP, rtol=0)


def test_y_does_not_depend_on_beta():
    got = region.effective_intervals(PAPER_GEOMETRY, model.pose_vector(middle=1.57), BOTH, "y", BOUND, "inner")
    assert got == [region.FULL_TURN]
    assert region.effective_intervals(PAPER_GEOMETRY, model.pose_vector(middle=0.0), BOTH, "y", BOUND, "inner") == []


@FAST
@given(st.sets(st.sampled_from("xyz"), min_size=1), st.sampled_from(["middle", "inner"]),
       st.floats(-math.pi, math.pi), st.floats(0.2e-6, 3e-6))
def test_endpoints_satisfy_the_bound_with_equality(axes, frame, other, bound):
    pose = model.pose_vector(inner=other) if frame == "middle" else model.pose_vector(middle=other)
    axes = sorted(axes)
    intervals = region.effective_intervals(PAPER_GEOMETRY, pose, BOTH, axes, bound, frame)
    for e in endpoints(intervals):
        assert max_abs_increment(PAPER_GEOMETRY, pose, BOTH, axes, frame, e) == pytest.approx(bound, rel=1e-9)
    # inside every interval the bound holds, just outside it does not
    for lo, hi in intervals:
        if (lo, hi) == region.FULL_TURN:
            continue
        w = region.width((lo, hi))
        for t in lo + w * np.array([0.01, 0.5, 0.99]):
            assert max_abs_increment(PAPER_GEOMETRY, pose, BOTH, axes, frame, t) <= bound
        assert max_abs_increment(PAPER_GEOMETRY, pose, BOTH, axes, frame, lo - 1e-6) > bound
        assert max_abs_increment(PAPER_GEOMETRY, pose, BOTH, axes, frame, hi + 1e-6) > bound


@FAST
@given(st.sampled_from(["x", "y", "z", "xy"]), st.floats(-3.0, 3.0), st.integers(-3, 3))
def test_intervals_repeat_with_the_period_of_a_turn(axes, other, turns):
    # Holding the other frame a whole number of turns away changes nothing.
    a = region.effective_intervals(PAPER_GEOMETRY, model.pose_vector(inner=other), BOTH, axes, BOUND, "middle")
    b = region.effective_intervals(PAPER_GEOMETRY, model.pose_vector(inner=other + turns * 2 * math.pi), BOTH, axes,
                                   BOUND, "middle")
    assert len(a) == len(b)
    assert np.allclose(np.array(a).reshape(-1), np.array(b).reshape(-1), atol=1e-9)
    # and the solved set is the same wherever the turn is started: membership is periodic
    probe = np.linspace(-math.pi, math.pi, 97)
    assert np.array_equal(region.contains(a, probe), region.contains(a, probe + 2 * math.pi * turns))


def test_a_range_across_the_seam_is_one_interval():
    # z around α = π: |sin(α+β)| small there too; the interval straddles ±π and is not split.
    got = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, "z", BOUND, "middle")
    assert len(got) == 2
    wrapped = [iv for iv in got if iv[0] > iv[1]]
    assert len(wrapped) == 1
    lo, hi = wrapped[0]
    assert region.contains(got, math.pi) and region.contains(got, -math.pi)
    assert region.width(wrapped[0]) == pytest.approx(region.width([iv for iv in got if iv[0] < iv[1]][0]), abs=1e-9)
    assert -math.pi <= lo < math.pi and -math.pi <= hi < math.pi


def test_x_and_y_together_is_the_intersection():
    x = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, "x", BOUND, "middle")
    y = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, "y", BOUND, "middle")
    xy = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, ["x", "y"], BOUND, "middle")
    probe = np.linspace(-math.pi, math.pi, 20001)
    assert np.array_equal(region.contains(xy, probe), region.contains(x, probe) & region.contains(y, probe))
    # x and z cannot be measured together (the paper's conclusion after eq. (16))
    assert region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, ["x", "z"], BOUND, "middle") == []


def test_frame_that_does_not_matter_gives_all_or_nothing():
    assert region.effective_intervals(PAPER_GEOMETRY, model.pose_vector(middle=math.pi / 2), BOTH, "xy", BOUND,
                                      "outer") == [region.FULL_TURN]
    assert region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, "xy", BOUND, "outer") == []


def test_eq17_and_eq18_exact_versus_printed():
    # (17) x∧y over α at β = 0; (18) z over α at β = 0. Printed figures come from k = 0.1.
    xy = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, "xy", BOUND, "middle")
    lo, hi = [iv for iv in xy if iv[0] > 0][0]
    assert lo == pytest.approx(math.acos(K) - STEP / 2, abs=1e-5)
    assert round(lo, 4) == 1.4675 and round(hi, 4) == 1.6741  # exact (solver)
    assert round(math.acos(0.1), 4) == 1.4706 and round(math.pi - math.acos(0.1), 4) == 1.6710  # printed
    z = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, "z", BOUND, "middle")
    zlo, zhi = [iv for iv in z if iv[0] < iv[1]][0]
    assert round(-zlo, 4) == 0.1033 and round(zhi, 4) == 0.1033  # exact (solver), vs printed 0.102
    assert round(math.asin(K), 4) == 0.1033
    # Erratum 4: the printed 0.102 is neither arcsin(0.1) = 0.1002 nor the exact 0.1033.
    assert round(math.asin(0.1), 4) == 0.1002
    assert region.PRINTED_EQ18[0][2] == 0.102
    # The printed (17) is slightly wider than its own k = 0.1 (1.4706 < arccos 0.1 = 1.47063) and
    # narrower than the exact range: its corners are inside the exact region.
    assert region.contains(xy, 1.4706) and region.contains(xy, 1.6710)


def test_printed_eq17_inside_exact_region_on_the_paper_station():
    probe_alpha = np.linspace(1.4706, 1.6710, 41)
    for beta in (-0.002, 0.0, 0.002):
        got = region.effective_intervals(PAPER_GEOMETRY, model.pose_vector(inner=beta), BOTH, "xy", BOUND, "middle")
        ok = region.contains(got, probe_alpha - 0.0)
        # α+β must also lie in the band; at β = ±0.002 the band's far edge is cut by the sum condition
        sum_ok = (probe_alpha + beta >= 1.4706) & (probe_alpha + beta <= 1.6710)
        assert np.all(ok[sum_ok])


def test_text_named_chain_has_no_eq17_region_where_eq17_says():
    # On the chain as the text names it (α = inner about x, β = middle about y), the poses of
    # eq. (17) give |Δf_x| ≈ Δθ·g ≈ 9.7e-6 g, ten times the bound.
    text = paper_text_geometry()
    pose = model.pose_vector(inner=1.5708, middle=0.0)  # α = 1.5708, β = 0 in the text's naming
    inc = model.increment(text, pose, BOTH)
    assert abs(inc[0]) > 9 * BOUND
    got = region.effective_intervals(text, pose, BOTH, "xy", BOUND, "inner")
    assert got == []


def test_region_map_matches_the_interval_solver():
    rmap = region.region_map(PAPER_GEOMETRY, [0, 0, 0], BOTH, ["x", "y"], BOUND, ["middle", "inner"], n=180)
    assert rmap.increments.shape == (180, 180, 3) and rmap.ok.shape == (180, 180)
    j = 90  # inner = 0 column
    assert rmap.b[j] == pytest.approx(0.0, abs=1e-12)
    solved = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, ["x", "y"], BOUND, "middle")
    assert np.array_equal(rmap.ok[:, j], region.contains(solved, rmap.a))
    assert np.array_equal(rmap.ok, rmap.within[..., 0] & rmap.within[..., 1])


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.integers(0, 2)] * 3), st.tuples(*[st.sampled_from([1, -1])] * 3),
       st.tuples(*[st.floats(-math.pi, math.pi)] * 3), st.tuples(*[st.floats(-1e-3, 1e-3)] * 3),
       st.sampled_from([("outer", "middle"), ("middle", "inner"), ("inner", "outer")]),
       st.integers(2, 40), st.integers(1, 50))
def test_region_map_in_blocks_is_the_whole_grid_bit_for_bit(axes_, signs, pose, move, frames, n, rows):
    """region_map works a few grid rows at a time (fewer new pages to fault in); the increments are
    elementwise, so any block size gives exactly what the whole grid at once gives."""
    geom = Geometry(axes_, signs)
    rmap = region.region_map(geom, pose, move, ["x", "z"], 1e-6, list(frames), n=n, rows=rows)
    i, j = (model.frame_index(f) for f in frames)
    grid = -math.pi + 2 * math.pi * np.arange(n) / n
    poses = np.empty((n, n, 3))
    poses[...] = pose
    poses[:, :, i] = grid[:, None]
    poses[:, :, j] = grid[None, :]
    whole = model.increment(geom, poses, np.asarray(move, float))
    assert np.array_equal(rmap.increments, whole)
    assert np.array_equal(rmap.within, np.abs(whole) <= 1e-6)
    assert np.array_equal(rmap.ok, np.all(np.abs(whole)[..., [0, 2]] <= 1e-6, axis=-1))


def test_region_map_rejects_one_frame_twice():
    with pytest.raises(ValueError):
        region.region_map(PAPER_GEOMETRY, [0, 0, 0], BOTH, "x", BOUND, ["middle", "middle"], n=16)


def test_other_chains_work_too():
    # A chain unlike the paper's, with a rotated mounting: solver endpoints still satisfy the bound.
    geom = Geometry.from_names({"outer": "y", "middle": "-z", "inner": "x"}, "specific-force",
                               mounting=np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0.0]]))
    pose = model.pose_vector(outer=0.4, inner=-0.3)
    move = model.pose_vector(middle=STEP, inner=STEP)
    # its x never gets below 4.7e-6 g over the middle frame; z does
    assert region.effective_intervals(geom, pose, move, ["x"], BOUND, "middle") == []
    intervals = region.effective_intervals(geom, pose, move, ["z"], BOUND, "middle")
    assert len(intervals) == 2
    for e in endpoints(intervals):
        assert max_abs_increment(geom, pose, move, ["z"], "middle", e) == pytest.approx(BOUND, rel=1e-9)


def test_plot_writes_svg_and_png(tmp_path):
    rmap = region.region_map(PAPER_GEOMETRY, [0, math.pi / 2, 0], BOTH, ["x", "y"], BOUND, ["middle", "inner"], n=91)
    for name in ("map.svg", "map.png"):
        path = tmp_path / name
        region.plot_region_map(rmap, path, station="paper", paper=True, pose=[0, math.pi / 2, 0],
                               move={"middle": STEP, "inner": STEP}, points=[[0, math.pi / 2, 0]])
        assert path.stat().st_size > 1000
    assert "eq. (17)" in (tmp_path / "map.svg").read_text()


def test_clip_to_travel():
    z = region.effective_intervals(PAPER_GEOMETRY, [0, 0, 0], BOTH, "z", BOUND, "middle")
    clipped = region.clip_to_travel(z, (-math.pi / 2, math.pi / 2))
    assert len(clipped) == 1 and np.allclose(clipped[0], [iv for iv in z if iv[0] < iv[1]][0])
    # a travel that reaches past +180° keeps part of the interval across the seam
    clipped = region.clip_to_travel(z, (-0.05, math.pi + 0.01))
    assert len(clipped) == 2
    assert clipped[0][0] == pytest.approx(-0.05) and clipped[1][1] == pytest.approx(-math.pi + 0.01)
    assert region.clip_to_travel(z, None) == z
    assert region.clip_to_travel([region.FULL_TURN], (-1.0, 1.0)) == [(-1.0, 1.0)]


@settings(max_examples=30, deadline=None)
@given(st.tuples(*[st.integers(0, 2)] * 3), st.tuples(*[st.sampled_from([1, -1])] * 3),
       st.tuples(*[st.floats(-math.pi, math.pi)] * 3), st.sets(st.sampled_from("xyz"), min_size=1),
       st.sampled_from(["outer", "middle", "inner"]), st.floats(0.3, 1.5), st.integers(0, 3))
def test_intervals_agree_with_a_dense_scan_on_any_chain(axes_, signs, pose, observed, frame, bound_ug, moved):
    # Completeness: nothing the solver misses or adds, compared with brute force on 20001 angles
    # (samples within 1e-6 rad of an endpoint are not compared: the scan cannot resolve them).
    geom = Geometry(axes_, signs)
    move = np.zeros(3)
    move[moved % 3] = STEP
    move[(moved + 1) % 3] = -STEP / 2  # two frames, unequal steps
    observed = sorted(observed)
    bound = bound_ug * 1e-6
    intervals = region.effective_intervals(geom, pose, move, observed, bound, frame)
    t = np.linspace(-math.pi, math.pi, 20001, endpoint=False)
    p = np.tile(np.asarray(pose, float), (t.size, 1))
    p[:, model.FRAME_INDEX[frame]] = t
    inc = model.increment(geom, p, move)[:, [model.AXIS_INDEX[a] for a in observed]]
    brute = np.all(np.abs(inc) <= bound, axis=1)
    solved = region.contains(intervals, t)
    ends = np.array(endpoints(intervals))
    if ends.size:
        near = np.min(np.abs((t[:, None] - ends[None, :] + math.pi) % (2 * math.pi) - math.pi), axis=1) < 1e-6
    else:
        near = np.zeros(t.size, dtype=bool)
    assert np.array_equal(brute[~near], solved[~near])
