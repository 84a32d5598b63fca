"""The difference a measurement's verdict uses, defined once, and its label in every table.

The difference is after − reference: the reference is the before window's mean, or in the
before-after-back design w₁·before + w₂·back, the before and back means interpolated linearly to the
after window's centre (w₁ + w₂ = 1, result.json's `weights`), which cancels a linear drift. With
w₁ = 1 and w₂ = 0 the one formula is also the plain design's, so a table holding both designs has
one label. The paper's Tables 3–5 print it with the opposite sign.
"""

from __future__ import annotations

BACK_DESIGN = "before-after-back"
PLAIN, WITH_BACK = "after − before", "after − (w₁·before + w₂·back)"
PAPER_PLAIN, PAPER_WITH_BACK = "before − after", "(w₁·before + w₂·back) − after"
DEFINITION = ("after − before of the window means; in the before-after-back design after − (w₁·before + "
              "w₂·back), the before and back means interpolated linearly to the after window's centre")


def any_back(measurements) -> bool:
    """Whether a run's measurement records (result.json's or the journal's) use the back design."""
    return any((m.get("design") or "") == BACK_DESIGN for m in measurements)


def label(measurements) -> str:
    """`difference (after − before)`, or `difference (after − (w₁·before + w₂·back))`."""
    return f"difference ({WITH_BACK if any_back(measurements) else PLAIN})"


def paper_label(measurements) -> str:
    """The paper's layout's column: `difference (before − after)`, or its back form."""
    return f"difference ({PAPER_WITH_BACK if any_back(measurements) else PAPER_PLAIN})"


__all__ = ["label", "paper_label", "any_back", "DEFINITION", "PLAIN", "WITH_BACK", "BACK_DESIGN"]
