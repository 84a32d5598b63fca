"""Noise measured, not assumed: the Allan-deviation analysis of a static hold (reports/analysis/allan.py), its
result.json keys, and a station carrying the fitted model (engine/model/noise_section.py)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.units import TIME, parse_quantity
from tiltlab.engine.model.noise import NoiseModel
from tiltlab.engine.model.station import parse_station
from tiltlab.reports.analysis.allan import analyse_axis

ROOT = Path(__file__).resolve().parents[1].parent
KEYS = {"tau_s", "adev_g", "adev_lo_g", "adev_hi_g", "white_density_g_rtHz", "bias_instability_g", "random_walk_g_rts"}


def test_the_fit_recovers_white_noise_and_random_walk():
    rate, n = 100.0, 100 * 3600 * 2
    rng = np.random.default_rng(3)
    density, k = 2e-6, 0.03e-6
    x = density * math.sqrt(rate / 2) * rng.standard_normal(n) + np.cumsum(k / math.sqrt(rate) * rng.standard_normal(n))
    a = analyse_axis("x", x, rate)
    assert a.white_density_g_rtHz == pytest.approx(density, rel=0.03)
    assert a.random_walk_g_rts == pytest.approx(k, rel=0.25)
    assert a.quantisation_g_s is None  # it does not show
    # the intervals bracket the estimate and widen at long τ (fewer degrees of freedom)
    assert all(lo < d < hi for lo, d, hi in zip(a.adev_lo_g, a.adev_g, a.adev_hi_g))
    rel = [(hi - lo) / d for lo, d, hi in zip(a.adev_lo_g, a.adev_g, a.adev_hi_g)]
    assert rel[-1] > 5 * rel[0]
    assert a.tau_s[-1] <= n / rate / 4


def test_quantisation_is_fitted_where_it_shows():
    """Quantisation in the Allan sense (ADEV = √3·Q/τ) is that of the integrated output: a sensor whose
    velocity increments are counted in quanta q (g·s) and differenced."""
    rate, n = 200.0, 200 * 600
    rng = np.random.default_rng(4)
    q = 1e-7  # g·s per count: coarse against 0.1 ug/sqrt(Hz) of white noise
    v = np.cumsum(0.1e-6 * math.sqrt(rate / 2) * rng.standard_normal(n + 1)) / rate
    # counted with a dither of one quantum, so that successive rounding errors are independent: the
    # error of each count then has σ = q/√6, which is Q
    x = np.diff(np.round(v / q + rng.uniform(-0.5, 0.5, n + 1)) * q) * rate
    a = analyse_axis("x", x, rate)
    assert a.quantisation_g_s is not None
    assert a.quantisation_g_s == pytest.approx(q / math.sqrt(6), rel=0.2)


def _gm(rng, n: int, rate: float, sigma: float, tau: float) -> np.ndarray:
    """A first-order Gauss–Markov process sampled at `rate`, started in its steady state."""
    from scipy.signal import lfilter

    phi = math.exp(-1.0 / (rate * tau))
    e = sigma * math.sqrt(1.0 - phi * phi) * rng.standard_normal(n)
    e[0] = sigma * rng.standard_normal()
    return lfilter([1.0], [1.0, -phi], e)


def _sigma_at_shipped_dwells(fitted: NoiseModel, true: NoiseModel) -> list[float]:
    from tiltlab.engine.model.noise import difference_sigma

    return [difference_sigma(fitted, t, 2.0) / difference_sigma(true, t, 2.0) for t in (20.0, 60.0)]


@pytest.mark.parametrize("seed", [5, 6])
def test_a_gauss_markov_drift_is_fitted_where_the_information_criterion_favours_it(seed):
    rate, n = 20.0, 20 * 3600 * 4
    rng = np.random.default_rng(seed)
    density, gm_sigma, gm_tau = 2e-6, 2e-6, 600.0
    x = density * math.sqrt(rate / 2) * rng.standard_normal(n) + _gm(rng, n, rate, gm_sigma, gm_tau)
    a = analyse_axis("x", x, rate)
    assert a.gauss_markov_sigma_g is not None and a.aic["with_gauss_markov"] < a.aic["without_gauss_markov"]
    true = NoiseModel(density=density, gm_sigma=gm_sigma, gm_tau=gm_tau)
    # the fitted model predicts σ of a difference at the shipped dwells within 10 %
    assert all(abs(r - 1) <= 0.10 for r in _sigma_at_shipped_dwells(a.model, true)), _sigma_at_shipped_dwells(a.model, true)
    j = a.to_json()
    assert j["white_density_g_rtHz_lo"] <= j["white_density_g_rtHz"] <= j["white_density_g_rtHz_hi"]
    # σ_GM and T come out short of their truth on a 4 h hold: their interval, corrected for that bias,
    # need not hold the estimate (docs/results.md)
    for key in ("white_density_g_rtHz", "gauss_markov_sigma_g", "gauss_markov_tau_s"):
        assert 0 <= j[f"{key}_lo"] < j[f"{key}_hi"], key
    # not fitted, null: the GM model has no flicker floor, and quantisation does not show
    assert j["bias_instability_g"] is j["bias_instability_g_lo"] is j["quantisation_g_s_hi"] is None


def test_a_random_walk_fit_predicts_sigma_at_the_shipped_dwells_with_an_interval_per_parameter():
    rate, n = 20.0, 20 * 3600 * 4
    rng = np.random.default_rng(3)
    density, k = 2e-6, 0.12e-6
    x = density * math.sqrt(rate / 2) * rng.standard_normal(n) + np.cumsum(k / math.sqrt(rate) * rng.standard_normal(n))
    a = analyse_axis("x", x, rate)
    assert all(abs(r - 1) <= 0.10 for r in _sigma_at_shipped_dwells(a.model, NoiseModel(density=density, random_walk=k)))
    j = a.to_json()
    assert set(j["aic"]) == {"without_gauss_markov", "with_gauss_markov"}
    for key in ("white_density_g_rtHz", "random_walk_g_rts"):
        assert 0 <= j[f"{key}_lo"] < j[f"{key}_hi"], key
    assert j["white_density_g_rtHz_lo"] < density < j["white_density_g_rtHz_hi"]


def _walk(seed: int, hours: float = 4.0) -> tuple[np.ndarray, NoiseModel]:
    """A hold at 20 Hz of white noise and a random walk, as bench/bench_allan_fit.py draws them."""
    rate, n = 20.0, int(20 * 3600 * hours)
    rng = np.random.default_rng(seed)
    density, k = 2e-6, 0.12e-6
    x = density * math.sqrt(rate / 2) * rng.standard_normal(n) + np.cumsum(k / math.sqrt(rate) * rng.standard_normal(n))
    return x, NoiseModel(density=density, random_walk=k)


def test_a_gauss_markov_term_the_aic_favours_is_not_taken_where_holds_without_one_gain_as_much():
    """Holds drawn from the model without the term often gain as much in the AIC from one (neighbouring
    τ share data, so the residuals are not independent, as the AIC takes them): the term is taken only
    past what 95 % of them gain. This random walk (the bench's seed 104) took T = 8.5 s before."""
    x, _true = _walk(104)
    a = analyse_axis("x", x, 20.0)
    gain = a.aic["without_gauss_markov"] - a.aic["with_gauss_markov"]
    assert gain > 0 and a.gauss_markov_sigma_g is None, a.aic
    assert gain < a.aic["critical_difference"]


def test_a_random_walk_fit_relative_to_its_model_predicts_sigma_without_a_gauss_markov_term():
    """Relative to the measured σ_A², the points that came out low weigh most: this walk's fit without
    the term (the bench's seed 111) came out 14 % short at 60 s, and a Gauss–Markov term of T = 791 s
    made up for it. Fitted relative to the model (REFINE passes), it needs none."""
    x, true = _walk(111)
    a = analyse_axis("x", x, 20.0)
    assert a.gauss_markov_sigma_g is None, a.aic
    ratios = _sigma_at_shipped_dwells(a.model, true)
    assert all(abs(r - 1) <= 0.10 for r in ratios), ratios


def _shipped_hold_h() -> float:
    params = yaml.safe_load((ROOT / "procedures" / "noise-allan.yaml").read_text(encoding="utf-8"))["params"]
    return parse_quantity(params["hold"], TIME).value / 3600.0


def test_the_shipped_holds_fit_predicts_sigma_at_the_shipped_dwells_within_ten_per_cent():
    """A 4 h hold's own σ of 60 s differences scatters about 4.5 % around the truth on this random walk,
    and the bench's seed 104 came out 12.6 % short, its fit 10.4 %: the shipped hold is long enough that
    these five draws, that seed among them, are within 10 %."""
    hours = _shipped_hold_h()
    for seed in range(100, 105):
        x, true = _walk(seed, hours)
        ratios = _sigma_at_shipped_dwells(analyse_axis("x", x, 20.0).model, true)
        assert all(abs(r - 1) <= 0.10 for r in ratios), (seed, ratios)


def _noise_run(tmp_path: Path, hold: str = "20 min") -> Path:
    from tiltlab.engine.app import session

    text = (ROOT / "procedures" / "noise-allan.yaml").read_text(encoding="utf-8")
    text = text.replace("station: stations/paper.yaml", f"station: {ROOT / 'procedures' / 'stations' / 'paper.yaml'}")
    text = text.replace("hold: 8 h", f"hold: {hold}")
    proc = tmp_path / "noise.yaml"
    proc.write_text(text, encoding="utf-8")
    out = tmp_path / "runs"
    session.start(str(proc), out=str(out), seed=1, reports=False)
    (run_dir,) = list(out.iterdir())
    return run_dir


@pytest.fixture(scope="module")
def noise_result(tmp_path_factory):
    from tiltlab.reports.render.write import write_all

    run_dir = _noise_run(tmp_path_factory.mktemp("allan"))
    write_all(run_dir, plots=True)
    return run_dir


def test_a_noise_hold_gives_result_json_noise_per_axis(noise_result):
    r = json.loads((noise_result / "result.json").read_text())
    assert set(r["noise"]) == {"x", "y", "z"}
    for a, n in r["noise"].items():
        assert KEYS <= set(n)
        assert len(n["tau_s"]) == len(n["adev_g"]) == len(n["adev_lo_g"]) == len(n["adev_hi_g"]) >= 8
        assert n["white_density_g_rtHz"] == pytest.approx(2e-6, rel=0.05)  # the paper station's 2 ug/sqrt(Hz)
        assert n["adev_g"][0] == pytest.approx(2e-6 / math.sqrt(2 * n["tau_s"][0]), rel=0.05)
    words = " ".join(r["summary"])
    assert "Noise of the y axis (Allan deviation over" in words and "white noise 2 µg/√Hz" in words
    md = (noise_result / "report.md").read_text()
    assert "## Noise (overlapping Allan deviation of the `noise` hold)" in md
    html = (noise_result / "report.html").read_text()
    assert 'id="plot-adev"' in html and 'id="noise"' in html


def test_a_station_can_carry_the_fitted_model_from_a_noise_result(noise_result, tmp_path):
    station = (ROOT / "procedures" / "stations" / "paper.yaml").read_text(encoding="utf-8")
    (tmp_path / "noise.json").write_text((noise_result / "result.json").read_text())
    text = station.replace("    density: 2 ug/sqrt(Hz)      # white noise (the simulator generates this)",
                           "    from: noise.json\n    density: 2 ug/sqrt(Hz)")
    st = parse_station(text, str(tmp_path / "paper.yaml"))
    r = json.loads((noise_result / "result.json").read_text())
    for a in "xyz":
        m = st.noise_models[a]
        assert m.density == pytest.approx(r["noise"][a]["white_density_g_rtHz"])
        assert m.random_walk == pytest.approx(r["noise"][a]["random_walk_g_rts"])
        assert m.date == "2026-12-15"  # the inline date wins over the run's
    assert st.noise.density == pytest.approx(2e-6)  # what the simulator generates stays the inline density


def test_a_station_from_a_noise_result_carries_its_gauss_markov_term(noise_result, tmp_path):
    from tiltlab.engine.model.noise import difference_sigma

    station = (ROOT / "procedures" / "stations" / "paper.yaml").read_text(encoding="utf-8")
    r = json.loads((noise_result / "result.json").read_text())
    r["noise"]["x"].update(gauss_markov_sigma_g=2e-6, gauss_markov_tau_s=600.0, bias_instability_g=None)
    (tmp_path / "noise.json").write_text(json.dumps(r))
    text = station.replace("    density: 2 ug/sqrt(Hz)      # white noise (the simulator generates this)",
                           "    from: noise.json\n    density: 2 ug/sqrt(Hz)")
    st = parse_station(text, str(tmp_path / "paper.yaml"))
    m = st.noise_models["x"]
    assert (m.gm_sigma, m.gm_tau) == (2e-6, 600.0) and not m.white_only
    assert difference_sigma(m, 60.0, 2.0) > 2 * difference_sigma(st.noise_models["y"], 60.0, 2.0)


def test_inline_noise_terms_and_their_errors():
    station = (ROOT / "procedures" / "stations" / "paper.yaml").read_text(encoding="utf-8")
    st = parse_station(station, str(ROOT / "procedures" / "stations" / "paper.yaml"))
    m = st.noise_models["y"]
    assert (m.density, m.bias_instability, m.random_walk) == pytest.approx((2e-6, 0.12e-6, 0.015e-6))
    assert m.date == "2026-12-15" and "noise-allan" in m.source
    gm = station.replace("    random_walk: 0.015 ug/sqrt(s)\n", "    gauss_markov: {sigma: 0.5 ug, tau: 1800 s}\n")
    m = parse_station(gm, "s.yaml").noise_models["x"]
    assert (m.gm_sigma, m.gm_tau, m.random_walk) == pytest.approx((0.5e-6, 1800.0, 0.0))
    for bad, code in (("random_walk: 0.015 ug/sqrt(s)", "random_walk: 0.015 ug"),
                      ("random_walk: 0.015 ug/sqrt(s)", "random_walk: -0.015 ug/sqrt(s)"),
                      ("    random_walk: 0.015 ug/sqrt(s)\n", "    from: missing.json\n")):
        with pytest.raises(DiagnosticError) as e:
            parse_station(station.replace(*((bad, code) if isinstance(code, str) else ())), "s.yaml")
        assert e.value.diagnostics[0].code in ("E203", "E206", "E210")
    assert NoiseModel().empty and not m.white_only


def test_a_run_on_a_station_with_a_noise_result_reports_with_that_model(noise_result, tmp_path):
    """The run folder's station copy names `from: noise.json` relative to the original station file;
    the reports resolve it there (the journal's station_file), not beside the copy."""
    from tiltlab.engine.app import session
    from tiltlab.reports.analysis.run import analyse_run

    station = (ROOT / "procedures" / "stations" / "paper.yaml").read_text(encoding="utf-8")
    (tmp_path / "noise.json").write_text((noise_result / "result.json").read_text())
    st_file = tmp_path / "paper.yaml"
    st_file.write_text(station.replace("    density: 2 ug/sqrt(Hz)      # white noise (the simulator generates this)",
                                       "    from: noise.json\n    density: 2 ug/sqrt(Hz)"), encoding="utf-8")
    proc = tmp_path / "p.yaml"
    proc.write_text("tiltlab: 1\nprocedure: p\nparams: {step: 10 arcsec, bound: 24 ug, dwell: 5 s}\nsteps:\n"
                    "  - start imu\n  - move middle to 1.9960013207406981 rad\n"
                    "  - measure: step middle by $step\n    axes: [y]\n", encoding="utf-8")
    out = tmp_path / "runs"
    session.start(str(proc), station_opt=str(st_file), out=str(out), seed=3, reports=False)
    (run_dir,) = list(out.iterdir())
    _, _, an, st = analyse_run(run_dir, cache=False)
    fit = json.loads((noise_result / "result.json").read_text())["noise"]["y"]
    assert st is not None and st.noise_models["y"].random_walk == pytest.approx(fit["random_walk_g_rts"])
    (m,) = an.measurements
    assert m.results["y"].sigma_source == "model"



# a fresh process (the suite's may hold threads, which rule the fork out): each fork made while the
# report's analysis runs, as the pid that made it (in a file: the processes it forks make theirs too),
# then whether this process imported allantools, and result.json's noise
REPORT = r"""
import json, os, sys
log = sys.argv[2]
os.register_at_fork(before=lambda: open(log, "a").write(f"{os.getpid()}\n"))
from tiltlab.reports.render.write import write_all
write_all(sys.argv[1], plots=False)
forks = open(log).read().split() if os.path.exists(log) else []
print(json.dumps({"by_this": forks.count(str(os.getpid())), "by_others": sorted(forks.count(p) for p in set(forks)
                  if p != str(os.getpid())), "allantools_here": "allantools" in sys.modules,
                  "noise": json.load(open(os.path.join(sys.argv[1], "result.json")))["noise"]}))
"""


def test_the_axes_of_a_noise_hold_are_fitted_in_processes_of_their_own_with_the_same_numbers(noise_result, tmp_path):
    """Each axis's fit, draws and intervals cost seconds whatever the hold's length: the three run side by
    side (engine/base/forked.py), forked by a process that imported allantools while this one read the
    hold (this one never imports it), and give the numbers they give one after another."""
    env = {k: v for k, v in os.environ.items() if k != "TILTLAB_REPORT_PARALLEL"}
    runs = [json.loads(subprocess.run([sys.executable, "-c", REPORT, str(noise_result), str(tmp_path / f"forks-{i}")],
                                      capture_output=True, text=True, check=True, timeout=300, env=e).stdout)
            for i, e in enumerate((env, {**env, "TILTLAB_REPORT_PARALLEL": "0"}))]
    # one fork here (the fitting process, the figures are off), three by it (one per axis); then none
    assert [(r["by_this"], r["by_others"], r["allantools_here"]) for r in runs] == [(1, [3], False), (0, [], True)]
    assert runs[0]["noise"] == runs[1]["noise"]
