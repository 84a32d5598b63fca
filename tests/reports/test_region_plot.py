"""The effective-angle map drawn for `tiltlab region --plot`."""

from __future__ import annotations

import math

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.gimbal import PAPER_GEOMETRY
from tiltlab.engine.model.region import region_map
from tiltlab.reports.render.region_plot import plot_region_map

STEP = 2 * math.pi / (180 * 3600)
BOTH = model.pose_vector(middle=STEP, inner=STEP)  # Δα = Δβ = 2″, the paper's move
BOUND = 1e-6


def test_plot_writes_svg_and_png(tmp_path):
    rmap = region_map(PAPER_GEOMETRY, [0, math.pi / 2, 0], BOTH, ["x", "y"], BOUND, ["middle", "inner"], n=91)
    for name in ("map.svg", "map.png"):
        path = tmp_path / name
        plot_region_map(rmap, path, station="paper", paper=True, pose=[0, math.pi / 2, 0],
                               move={"middle": STEP, "inner": STEP}, points=[[0, math.pi / 2, 0]])
        assert path.stat().st_size > 1000
    assert "eq. (17)" in (tmp_path / "map.svg").read_text()
