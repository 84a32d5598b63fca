"""The group rule and the summary sentences on adversarial groups: every sentence is checked against
the lists it is built from (the same lists result.json gives as resolution.<axis>)."""

from __future__ import annotations

import pytest

from tiltlab.reports.analysis import measurements as A

UG = 1e-6


def group(step, e, verdicts, axis="y"):
    v = A.group_verdict(verdicts)
    ga = A.GroupAxis(axis, len(verdicts), e, None, None, None, None, None, None, list(verdicts), v)
    return A.Group(f"k{step}", step, 1, None, {}, {}, [axis], [step], {axis: ga})


def bracket(*groups, true_g=None):
    return A.resolution_bracket(list(groups), "y", true_g)


@pytest.mark.parametrize("verdicts, expected", [
    (["resolved"] * 3, "resolved"),
    (["resolved", "inconclusive", "inconclusive"], "inconclusive"),  # the 0.747, 0.496, 0.496
    (["resolved", "resolved", "unresolved"], "mixed"),
    (["unresolved", "inconclusive"], "unresolved"),
    (["resolved", "no-data"], "inconclusive"),  # not every repeat resolved
    (["below-noise", "below-noise"], "below-noise"),
    (["degenerate"], "degenerate"),
    ([], "no-data"),
])
def test_the_worst_repeat_decides(verdicts, expected):
    assert A.group_verdict(verdicts) == expected


def test_the_reported_overclaim_is_gone():
    """Ratios 0.747, 0.496, 0.496 at 12.5 µg (resolved, inconclusive, inconclusive), 8 µg inconclusive,
    20 µg resolved: the group at 12.5 µg is not resolved, and the sentence names the smaller steps."""
    r = bracket(group(1, 8 * UG, ["inconclusive"] * 3), group(2, 12.5 * UG, ["resolved", "inconclusive", "inconclusive"]),
                group(3, 20 * UG, ["resolved"] * 3))
    assert (r.lower_g, r.upper_g, r.inconclusive_g) == (None, 20 * UG, [8 * UG, 12.5 * UG])
    s = r.statement
    assert s.startswith("The y axis resolution is 20 µg or better: every repeat of the step of 20 µg produced")
    assert "No smaller step was tested" not in s
    assert "Smaller steps were tested (8 µg and 12.5 µg) but gave no definite failure" in s
    assert "2 steps (8 µg and 12.5 µg) were inconclusive" in s
    assert "every step tested" not in s


def test_a_mixed_group_counts_as_failed_and_says_why():
    r = bracket(group(1, 5 * UG, ["unresolved"] * 3), group(2, 12.5 * UG, ["resolved", "unresolved", "unresolved"]),
                group(3, 20 * UG, ["resolved"] * 3))
    assert (r.lower_g, r.upper_g, r.mixed_g) == (12.5 * UG, 20 * UG, [12.5 * UG])
    s = r.statement
    assert "lies between 12.5 µg and 20 µg" in s and "the step of 12.5 µg did not in every repeat." in s
    assert "At 12.5 µg the repeats disagreed" in s and "count as not resolved" in s


def test_monotonicity_broken_names_both_steps():
    r = bracket(group(1, 5 * UG, ["resolved"] * 3), group(2, 9 * UG, ["unresolved"] * 3),
                group(3, 11 * UG, ["resolved"] * 3), group(4, 20 * UG, ["resolved"] * 3))
    assert (r.lower_g, r.upper_g, r.monotone) == (9 * UG, 11 * UG, False)
    s = r.statement
    assert "the step of 9 µg failed where the smaller 5 µg passed" in s
    assert "every repeat of the 2 steps of 11 µg and 20 µg produced at least half" in s


def test_only_failures_names_the_larger_steps_that_were_not_resolved():
    r = bracket(group(1, 5 * UG, ["unresolved"]), group(2, 8 * UG, ["unresolved"]), group(3, 20 * UG, ["inconclusive"]))
    assert (r.lower_g, r.upper_g) == (8 * UG, None)
    s = r.statement
    assert s.startswith("The y axis resolution is coarser than 8 µg")
    assert "no larger step was resolved (20 µg tested)" in s


def test_no_definite_verdict():
    r = bracket(group(1, 5 * UG, ["inconclusive"]), group(2, 8 * UG, ["below-noise"]))
    assert r.statement.startswith("No resolution can be given for the y axis: none of its 2 steps gave a definite")
    assert "1 step (5 µg) was inconclusive" in r.statement and "1 step (8 µg) was below the noise" in r.statement


def test_the_sentence_cannot_name_a_step_the_lists_do_not_have():
    """Every µg figure in the sentence is one of the bracket's lists (fuzzed over verdict mixes)."""
    import itertools
    import re

    steps = [2 * UG, 5 * UG, 8 * UG, 12.5 * UG, 20 * UG]
    kinds = [["resolved"] * 2, ["unresolved"] * 2, ["resolved", "unresolved"], ["resolved", "inconclusive"],
             ["below-noise"]]
    for combo in itertools.product(range(len(kinds)), repeat=3):
        gs = [group(i, steps[i + 1], kinds[k]) for i, k in enumerate(combo)]
        r = A.resolution_bracket(gs, "y")
        named = {float(x) for x in re.findall(r"(\d+(?:\.\d+)?) µg", r.statement)}
        allowed = {round(v / UG, 6) for v in r.resolved_g + r.unresolved_g + r.mixed_g + r.inconclusive_g + r.untestable_g}
        assert named <= allowed, (combo, r.statement)
        if r.upper_g is not None:
            assert all(e in r.resolved_g for e in [r.upper_g])
            assert not any(e >= r.upper_g for e in r.unresolved_g + r.mixed_g)


def test_the_one_line_form_says_no_more_than_the_lists():
    """The summary's first line per axis (reports/analysis/axis_line.py) from the same lists as the statement."""
    from tiltlab.reports.analysis.result import _resolution

    def line(*groups):
        return A.short_statement("y", _resolution(bracket(*groups)))

    assert line(group(1, 8 * UG, ["inconclusive"]), group(2, 20 * UG, ["resolved"])) == \
        "y: resolution ≤ 20 µg (smaller steps tested gave no definite failure; no lower limit)"
    assert line(group(1, 20 * UG, ["resolved"])) == "y: resolution ≤ 20 µg (no smaller step was tested; no lower limit)"
    assert line(group(1, 5 * UG, ["resolved"]), group(2, 8 * UG, ["unresolved"])) == \
        "y: resolution coarser than 8 µg (no larger step was tested)"
    assert line(group(1, 8 * UG, ["unresolved"]), group(2, 20 * UG, ["inconclusive"])) == \
        "y: resolution coarser than 8 µg (no step tested was resolved)"
    assert line(group(1, 5 * UG, ["resolved"]), group(2, 8 * UG, ["unresolved"]), group(3, 20 * UG, ["mixed"])) == \
        "y: resolution coarser than 20 µg (no larger step was tested)"
    assert line(group(1, 5 * UG, ["inconclusive"])) is None
