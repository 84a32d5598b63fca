"""The paper's two namings of the frames, for the tests that show why the model follows eq. (1)'s.

Eq. (1) is R_y(β)·R_x(α)·R_z(γ): as a chain that is outer about z (γ), middle about x (α), inner about
y (β); engine/model/gimbal.py's PAPER_GEOMETRY and procedures/stations/paper.yaml follow it because
Tables 1 and 2 and eq. (17)/(18) only follow from it. The paper's text ("rotate the outer frame, inner
frame and middle frame ... by γ, α and β") names inner = α about x and middle = β about y; under that
naming its 8-step process leaves eq. (17) (docs/paper-notes.md, "Frame naming").
"""

from tiltlab.engine.model.gimbal import Geometry

PAPER_SYMBOLS = {"gamma": "outer", "alpha": "middle", "beta": "inner"}  # eq. (1)'s naming
PAPER_TEXT_SYMBOLS = {"gamma": "outer", "alpha": "inner", "beta": "middle"}  # the text's naming


def paper_text_geometry(output: str = "gravity-vector", local_g: float = 1.0) -> Geometry:
    """The chain as the paper's text names it: outer about z (γ), middle about y (β), inner about x (α)."""
    return Geometry.from_names({"outer": "z", "middle": "y", "inner": "x"}, output, local_g)
