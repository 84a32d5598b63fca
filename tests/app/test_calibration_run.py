"""A calibration run end to end on the simulated station: the runtime visits the positions, the reports
fit them from samples.rec, and the outputs (result.json `calibration`, calibration.json, the imucal
export, the report section) hold the simulator's truth within 4σ; a station that references the
calibration then reads corrected values."""

import json
import math

import numpy as np
import pytest
from runtime_helpers import events, only_run_dir, run, station_variant, write_procedure

from tiltlab.drivers.sim.imu import ImuSimParams
from tiltlab.engine.model import calibration_fit as cal
from tiltlab.engine.model.station import load_station
from tiltlab.reports.analysis.calibration import IMUCAL_FILE, imucal_document
from tiltlab.reports.render.write import write_all

# The paper station with K2 and without the effects outside the model (drift, temperature): what is left
# is white noise of 2 µg/√Hz, the play (re-centred by every slew) and the 0.01 µg output LSB.
TRUTH_STATION = {
    "    drift: {model: gauss-markov, sigma: 0.5 ug, tau: 1800 s}\n": "",
    "    bias_tc: {x: 2 ug/degC, y: -1.5 ug/degC, z: 3 ug/degC}\n": "    k2: {x: 25 ug/g^2, y: -15 ug/g^2, z: 40 ug/g^2}\n",
    "scale_factor: {x: 120 ppm, y: -80 ppm, z: 60 ppm}": "scale_factor: {x: 320 ppm, y: -180 ppm, z: 260 ppm}",
}
STEPS = ("  - start imu\n  - home\n  - calibrate: tumble 24\n    fit: [bias, scale_factor, misalignment, k2]\n"
         "  - home\n")
KEYS = {"model", "bias_g", "scale_factor", "misalignment_rad", "k2_per_g", "sigma", "residual_rms_g", "chi2", "table",
        "dof", "positions"}


def flat(c: dict) -> tuple[np.ndarray, np.ndarray]:
    groups = ("bias_g", "scale_factor", "misalignment_rad", "k2_per_g")
    v = np.array([c[g][k] for g in groups for k in c[g]], dtype=float)
    s = np.array([c["sigma"][g][k] for g in groups for k in c["sigma"][g]], dtype=float)
    return v, s


def truth(station) -> np.ndarray:
    p = ImuSimParams.from_station(station)
    m = p.misalignment
    return np.concatenate([p.bias, p.scale_factor, [m[0, 1], m[0, 2], m[1, 0], m[1, 2], m[2, 0], m[2, 1]], p.k2])


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cal")
    st = station_variant(tmp, "truth", TRUTH_STATION)
    proc = write_procedure(tmp, STEPS, name="tumble", station=st, params="{dwell: 10 s, settle: 2 s}")
    res, *_ = run(proc, tmp / "runs", seed=5)
    assert res.status == "completed"
    run_dir = only_run_dir(tmp / "runs")
    result = write_all(run_dir, formats=("json", "md", "html"), plots=False)  # the figure: test below
    return tmp, st, run_dir, result


def test_the_run_recovers_the_simulators_truth_within_4_sigma(calibrated):
    _, st, run_dir, result = calibrated
    c = result["calibration"]
    assert set(c) == KEYS
    v, s = flat(c)
    z = (v - truth(load_station(st))) / s
    assert np.all(np.abs(z) < 4), z
    assert c["dof"] == 24 * 3 - 15 and not c["model"]["sigma_scaled"] and c["model"]["p_value"] > 1e-3
    assert len(c["positions"]) == 24 and all(p["n"] == 10 * 200 + 1 for p in c["positions"])
    assert c["residual_rms_g"] < 3 * c["positions"][0]["sigma_g"]["x"]


def test_the_means_are_recomputed_from_the_samples_and_agree_with_the_runtime(calibrated):
    _, _, run_dir, result = calibrated
    live = events(run_dir, "calibration_position")
    assert [e["index"] for e in live] == list(range(1, 25))  # numbered from 1, as measurements are
    for e, p in zip(live, result["calibration"]["positions"]):
        for a in "xyz":
            assert p["mean_g"][a] == pytest.approx(e["mean_g"][a], abs=2e-10)
        assert p["input_g"] == e["input_g"] and p["pose_deg"] == e["pose_deg"]


def test_the_check_predicted_the_run(calibrated):
    """One meaning (engine/core/interpreter.py): the check's positions are the run's, its σ is the fit's (the
    residuals agree with the noise model here, so σ is not widened), its duration is the run's station time."""
    from tiltlab.engine.app import session
    from tiltlab.engine.lang import parser as dsl

    tmp, st, run_dir, result = calibrated
    predicted = session.check(dsl.load_procedure(tmp / "tumble.yaml"), load_station(st))
    (plan,) = predicted.calibrations
    c = result["calibration"]
    assert [p["pose_deg"] for p in plan.positions] == [p["pose_deg"] for p in c["positions"]]
    assert [p["input_g"] for p in plan.positions] == [p["input_g"] for p in c["positions"]]
    v_pred, v_fit = flat({**c, "sigma": plan.predicted_sigma})[1], flat(c)[1]
    assert v_fit == pytest.approx(v_pred, rel=1e-3)  # the fit's σ at its K1 against the nominal K1 = I
    t_run = events(run_dir, "run_end")[0]["t"]
    assert abs(predicted.duration_s - t_run) <= 0.01 * t_run, (predicted.duration_s, t_run)
    fit = next(ln for ln in result["summary"] if ln.startswith("Calibration (tumble"))  # after the parameters
    assert "Calibration (tumble 24, 24 positions): fitted bias, scale_factor, misalignment, k2" in fit
    assert "agree with the noise model" in fit


def test_calibration_json_and_the_imucal_export(calibrated):
    _, _, run_dir, result = calibrated
    doc = json.loads((run_dir / "calibration.json").read_text())
    assert doc["schema"] == "tiltlab-calibration" and doc["calibration"] == json.loads(json.dumps(result["calibration"]))
    im = json.loads((run_dir / IMUCAL_FILE).read_text())
    assert im == json.loads(json.dumps(imucal_document(result["calibration"], im["comment"].split(" tiltlab")[0])))
    assert set(im) == {"acc_unit", "gyr_unit", "from_acc_unit", "from_gyr_unit", "comment", "K_a", "R_a", "b_a",
                       "K_g", "R_g", "K_ga", "b_g", "cal_type", "_format_version"}
    # imucal's correction, acc = R_a⁻¹·K_a⁻¹·(raw − b_a), applied to each position's mean, gives back the input
    # (in m/s²) up to what the format cannot hold: K2·a² (≤ 40 µg here) and the noise
    inv = np.linalg.inv(np.array(im["R_a"])) @ np.linalg.inv(np.array(im["K_a"]))
    for p in result["calibration"]["positions"]:
        raw = np.array([p["mean_g"][a] for a in "xyz"])
        acc = inv @ (raw - np.array(im["b_a"]))
        a = np.array([p["input_g"][k] for k in "xyz"])
        assert np.max(np.abs(acc / 9.80665 - a)) < 45e-6


def test_the_report_has_the_calibration_section(calibrated):
    from tiltlab.reports.render.calibration_section import html_section

    _, _, run_dir, result = calibrated
    md = (run_dir / "report.md").read_text()
    assert "## Calibration" in md and "| misalignment M | xy |" in md and "| 24 | +x-y up |" in md
    html = (run_dir / "report.html").read_text()
    assert 'id="calibration-parameters"' in html and 'id="calibration-residuals"' in html
    assert 'id="plot-calibration"' not in html  # written without figures
    drawn = "\n".join(html_section(result, plots=True))
    assert 'id="plot-calibration"' in drawn and "data:image/png;base64," in drawn


def test_a_station_that_references_the_calibration_reads_corrected_values(calibrated, tmp_path, monkeypatch):
    tmp, st, run_dir, _ = calibrated
    text = st.read_text().replace("  rate: 200 Hz\n", f"  rate: 200 Hz\n  calibration: {run_dir / 'calibration.json'}\n")
    corrected = tmp_path / "corrected.yaml"
    corrected.write_text(text)
    proc = write_procedure(tmp_path, STEPS.replace("tumble 24", "tumble 6"), name="again", station=corrected,
                           params="{dwell: 10 s, settle: 2 s}")
    from tiltlab.engine.app import session

    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    session.start(str(proc), out=tmp_path / "runs", seed=11, reports=True)  # the station's own drivers, wrapped
    again = only_run_dir(tmp_path / "runs")
    start = events(again, "run_start")[0]
    assert start["drivers"]["imu"]["calibration"] == str(run_dir / "calibration.json")
    c = json.loads((again / "result.json").read_text())["calibration"]
    v, s = flat(c)
    first = flat(json.loads((run_dir / "result.json").read_text())["calibration"])[1]
    # a fresh seed on corrected readings: every parameter is zero within the two calibrations' noise
    assert np.all(np.abs(v) < 4 * np.hypot(s, first)), v / np.hypot(s, first)


def test_a_missing_calibration_file_is_a_positioned_error(tmp_path):
    from tiltlab.drivers.factory import validate_station
    from tiltlab.engine.lang.diagnostics import DiagnosticError

    st = station_variant(tmp_path, "nocal", {"  rate: 200 Hz\n": "  rate: 200 Hz\n  calibration: nowhere.json\n"})
    with pytest.raises(DiagnosticError) as e:
        validate_station(load_station(st))
    d = e.value.diagnostics[0]
    assert d.code == "E211" and d.line == 30 and "nowhere.json" in d.message


def test_a_calibration_without_a_fit_cannot_be_applied(tmp_path):
    from tiltlab.drivers.factory import validate_station
    from tiltlab.engine.lang.diagnostics import DiagnosticError

    (tmp_path / "nofit.json").write_text(json.dumps({"calibration": {
        "bias_g": {"x": None, "y": None, "z": None}, "scale_factor": {"x": 0, "y": 0, "z": 0},
        "misalignment_rad": {k: 0 for k in cal.MISALIGNMENT_KEYS}, "k2_per_g": {"x": 0, "y": 0, "z": 0}}}))
    (tmp_path / "junk.json").write_text("{not json")
    for name, why in (("nofit.json", "no fitted parameters"), ("junk.json", "not JSON")):
        st = station_variant(tmp_path, "st-" + name[:4], {"  rate: 200 Hz\n": f"  rate: 200 Hz\n  calibration: {name}\n"})
        with pytest.raises(DiagnosticError) as e:
            validate_station(load_station(st))
        assert e.value.diagnostics[0].code == "E211" and why in e.value.diagnostics[0].message


def cut_after(run_dir, out, positions: int):
    """A copy of the run folder with the journal as a run killed after `positions` positions leaves it."""
    out.mkdir()
    for name in ("procedure.yaml", "station.yaml", "samples.rec"):
        (out / name).write_bytes((run_dir / name).read_bytes())
    keep, seen = [], 0
    for line in (run_dir / "journal.jsonl").read_text().splitlines():
        keep.append(line)
        if '"event": "calibration_position"' in line:
            seen += 1
            if seen == positions:
                break
    (out / "journal.jsonl").write_text("\n".join(keep) + "\n")
    return out


def test_a_run_cut_short_keeps_its_positions_and_says_so(calibrated, tmp_path):
    _, _, run_dir, _ = calibrated
    # after the circles about x and y (16 positions) every parameter is still identified ...
    c = write_all(cut_after(run_dir, tmp_path / "c16", 16), formats=("json",))["calibration"]
    assert len(c["positions"]) == 16 and "16 of 24 positions" in c["model"]["error"] and c["chi2"] is not None
    # ... after 10, x has seen only 0 and -0.707 g: its scale factor and K2 alias, and the report says so
    c = write_all(cut_after(run_dir, tmp_path / "c10", 10), formats=("json",))["calibration"]
    assert len(c["positions"]) == 10 and c["chi2"] is None and "no fit: axis x" in c["model"]["error"]
    assert all(p["mean_g"]["x"] is not None for p in c["positions"])


def test_a_step_done_again_by_resume_counts_once(calibrated, tmp_path):
    """A resumed run that re-ran the calibrate step journals a second calibration_start: the reports fit
    the later one (here the same positions again, after a first attempt cut off after 5)."""
    _, _, run_dir, result = calibrated
    lines = (run_dir / "journal.jsonl").read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if '"event": "calibration_start"' in line)
    cut = [i for i, line in enumerate(lines) if '"event": "calibration_position"' in line][4]
    doubled = lines[:cut + 1] + lines[first:]
    out = tmp_path / "resumed"
    out.mkdir()
    for name in ("procedure.yaml", "station.yaml", "samples.rec"):
        (out / name).write_bytes((run_dir / name).read_bytes())
    (out / "journal.jsonl").write_text("\n".join(doubled) + "\n")
    c = write_all(out, formats=("json",))["calibration"]
    assert len(c["positions"]) == 24 and c["model"]["error"] is None
    assert c["bias_g"] == pytest.approx(result["calibration"]["bias_g"], abs=1e-15)


def test_station_k2_reaches_the_output(tmp_path):
    """sim.k2 is the second-order term on each axis's own input: +x up and x down differ from the linear
    model by the same K2·g² on x."""
    st = load_station(station_variant(tmp_path, "k2", {
        "    drift: {model: gauss-markov, sigma: 0.5 ug, tau: 1800 s}\n": "",
        "    lsb: 0.01 ug": "    lsb: 0 ug\n    k2: {x: 30 ug/g^2}"}))
    assert ImuSimParams.from_station(st).k2 == pytest.approx([30e-6, 0, 0])
    assert math.isclose(cal.mean_sigma(2e-6, 200, 201), 2e-6 * math.sqrt(100 / 201))
