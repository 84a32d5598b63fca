"""The report's figure of the gyro rate transfer: each axis's residuals from its fitted line against
the input rate (reports/render/plots.py, `gyro_figure`; docs/results.md "Gyro rate transfer")."""

import base64
import json
import struct
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_a_rate_transfer_report_draws_the_residuals_against_rate(tmp_path):
    from tiltlab.engine.app import session
    from tiltlab.reports.render.write import write_all

    text = (ROOT / "tests/data/procedures/gyro-rate-transfer-short.yaml").read_text(encoding="utf-8")
    text = text.replace("station: ../stations/rate-table-modbus.yaml",
                        f"station: {ROOT / 'procedures/stations/rate-table.yaml'}")
    proc = tmp_path / "rate.yaml"
    proc.write_text(text, encoding="utf-8")
    result = session.start(str(proc), out=tmp_path / "runs", seed=2, reports=False)
    write_all(result.run_dir, plots=True)
    r = json.loads((result.run_dir / "result.json").read_text())
    assert sorted(r["gyro"]) == ["x", "y", "z"]
    html = (result.run_dir / "report.html").read_text()
    assert 'id="plot-gyro"' in html
    start = html.index('id="plot-gyro"')
    b64 = html[start:].split("base64,", 1)[1].split('"', 1)[0]
    png = base64.b64decode(b64)
    width, height = struct.unpack(">II", png[16:24])
    assert width == 1150 and height > 200  # the page's figure width, shown unscaled
    caption = html[start:].split("<figcaption>", 1)[1].split("</figcaption>", 1)[0]
    assert "residual" in caption and "deg/h" in caption
