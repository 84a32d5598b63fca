"""A step's statement as the terminal prints it (engine/app/step_text.py): each parameter followed by
its value, radians also in degrees, a pose target by what it solves for."""

from pathlib import Path

from tiltlab.engine.app.step_text import step_text
from tiltlab.engine.lang.parser import load_procedure

ROOT = Path(__file__).resolve().parents[2]


def test_a_parameter_is_followed_by_its_value_and_radians_by_degrees():
    proc = load_procedure(ROOT / "procedures" / "paper-triaxial-8step.yaml")
    assert step_text("step inner by $step", proc) == "step inner by $step (2 arcsec)"
    assert step_text("move middle to 1.5 rad", proc) == "move middle to 1.5 rad (85.943669°)"


def test_a_pose_target_reads_as_what_it_solves_for_not_as_its_record():
    proc = load_procedure(ROOT / "procedures" / "triaxial-resolution.yaml")
    assert step_text("move middle to $xy_5ug", proc) == "move middle to $xy_5ug (5 µg on y)"
    assert step_text("move middle to $z_12_5ug", proc) == "move middle to $z_12_5ug (12.5 µg on z)"
