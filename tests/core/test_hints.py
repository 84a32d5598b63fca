"""The checker's hints lead to a file that passes, W451 says what the case is, and W458 is given where the
paper's printed ranges mean something (its own 1 µg bound and 2″ step) and nowhere else."""

from __future__ import annotations

import re
from pathlib import Path

from tiltlab.engine.core.check import hints
from tiltlab.engine.core.check.checker import check, resolve_station
from tiltlab.engine.lang.parser import load_procedure

REPO = Path(__file__).resolve().parents[2]
STATION = REPO / "procedures" / "stations" / "paper.yaml"


def _check_text(text: str, tmp_path, name="p.yaml", station=None):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    proc = load_procedure(str(path))
    return check(proc, resolve_station(proc, station))


def _codes(result, line=None):
    return {d.code for d in result.diagnostics if line is None or d.line == line}


def test_following_w451s_hint_on_the_8_step_gives_a_file_that_passes(tmp_path):
    """Issue 15 item 11: the hint's pose ("middle to 2.955559 deg") gave W452 at the file's 60 s dwell;
    the hint now proposes the dwell with the pose, and the file it leads to has no finding at that step."""
    # on a station whose noise is white (the shipped one's drift terms make half of 1 µg undecidable at
    # any dwell: the next test), as the paper's own station file would have it
    white = tmp_path / "white.yaml"
    station_text = STATION.read_text(encoding="utf-8")
    for line in ("    bias_instability: 0.12 ug\n", "    random_walk: 0.015 ug/sqrt(s)\n"):
        assert station_text.count(line) == 1
        station_text = station_text.replace(line, "")
    white.write_text(station_text, encoding="utf-8")
    text = (REPO / "procedures" / "paper-triaxial-8step.yaml").read_text(encoding="utf-8")
    text = text.replace("station: stations/paper.yaml", f"station: {white}")
    first = _check_text(text, tmp_path)
    (w,) = [d for d in first.diagnostics if d.code == "W451" and d.line == 26]
    m = re.search(r"(\w+) to ([-\d.]+) deg \(the others held\).*?(?:`design: ([\w-]+)` and )?`dwell: ([^`]+)`",
                  w.hint)
    assert m, w.hint
    frame, angle, design, dwell = m.groups()
    assert frame == "middle"
    fixed = text.replace("  - move middle to 0 deg ", f"  - move middle to {angle} deg ", 1)
    keys = f"\n    dwell: {dwell}" + (f"\n    design: {design}" if design else "")
    fixed = fixed.replace("    axes: [z]", "    axes: [z]" + keys, 1)
    assert fixed.count(angle) == 1 and f"dwell: {dwell}" in fixed
    again = _check_text(fixed, tmp_path, "fixed.yaml")
    assert again.ok
    assert not _codes(again, 26), again.diagnostics  # step 7 (line 26) has no finding left at all


def test_where_no_dwell_can_decide_the_proposed_increment_the_hint_says_so_instead_of_a_dwell(tmp_path):
    """On the shipped station (white noise, bias instability and random walk) half of 1 µg cannot be
    decided at any dwell, in either design: the hint says so rather than proposing a dwell that W452
    would refuse next."""
    eight = load_procedure(str(REPO / "procedures" / "paper-triaxial-8step.yaml"))
    (w,) = [d for d in check(eight, resolve_station(eight, None)).diagnostics if d.code == "W451" and d.line == 26]
    assert "middle to 2.955559 deg" in w.hint and "`dwell:" not in w.hint
    assert "no dwell decides that increment against this station's noise" in w.hint


def test_w451_on_a_first_order_increment_below_a_large_bounds_floor_says_so(tmp_path):
    """The hint said "the pose is at (or next to) the centre of the effective range" for an increment
    that is first order and only below the floor of a 1 mg bound."""
    text = (f"tiltlab: 1\nprocedure: fo\nstation: {STATION}\nparams: {{step: 2 arcsec, bound: 1 mg}}\n"
            "steps:\n  - start imu\n  - move middle to 45 deg\n  - measure: step middle by $step\n    axes: [y]\n")
    r = _check_text(text, tmp_path)
    (w,) = [d for d in r.diagnostics if d.code == "W451"]
    assert "second-order" not in w.message
    assert "centre of the effective range" not in w.hint and "first order" in w.hint


def test_w451_at_the_centre_still_says_so():
    assert "centre of the effective range" in hints.degenerate_hint(True, 1e-8, 1e-6)


def test_w458_only_in_the_papers_own_case(tmp_path):
    """Issue 15 item 10: W458 fired on a z procedure (bound 24 µg, pose 24.36°) whose increments its own
    bound accepts, and not on the staircase (poses at 101.9° and 114.4°): the printed ranges are for the
    paper's 1 µg bound and 2″ step, so only there is the pose held against them."""
    z = (f"tiltlab: 1\nprocedure: z\nstation: {STATION}\nparams: {{step: 10 arcsec, bound: 24 ug, dwell: 60 s}}\n"
         "steps:\n  - start imu\n  - move middle to 24.36 deg\n  - measure: step middle by $step\n    axes: [z]\n")
    assert "W458" not in _codes(_check_text(z, tmp_path))
    stair = load_procedure(str(REPO / "procedures" / "resolution-staircase.yaml"))
    assert "W458" not in _codes(check(stair, resolve_station(stair, None)))
    # the paper's case on the text-named chain still gets it (docs/checking.md, docs/paper-notes.md)
    eight = load_procedure(str(REPO / "procedures" / "paper-triaxial-8step.yaml"))
    text_named = REPO / "tests" / "data" / "stations" / "paper-text-naming.yaml"
    assert "W458" in _codes(check(eight, resolve_station(eight, str(text_named))))


def test_paper_case_rule():
    two = hints.PAPER_STEP_RAD
    assert hints.paper_ranges_apply(1e-6, {"inner": two, "middle": two})
    assert hints.paper_ranges_apply(1e-6, {"middle": -two})
    assert not hints.paper_ranges_apply(24e-6, {"middle": two})
    assert not hints.paper_ranges_apply(1e-6, {"middle": 5 * two})


def test_a_proposed_dwell_is_written_as_a_person_writes_it_and_decides():
    from tiltlab.engine.lang import units as u

    for need in (7.2, 95.0, 333.0, 577.0, 3601.0):
        value, text = hints.nice_dwell(need)
        assert value >= need and u.parse_quantity(text, u.TIME).value == value
    assert hints.choose_dwell(577.0, lambda t: True) == "15 min"  # 1.5 × 9.6 min, rounded up
    # with a drift σ grows again beyond some dwell: a shorter margin, down to the threshold rounded up
    assert hints.choose_dwell(577.0, lambda t: t <= 700) == "580 s"
