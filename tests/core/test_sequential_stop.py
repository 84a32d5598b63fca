"""`stop_when_decided: P` on the simulated station (drivers/sim/imu.py, real dead-band physics): the
after window ends at the first look whose verdict is decided, the journal says where, `tiltlab check`
gives the expected and the longest station time, and the reports judge the shorter window."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tiltlab.engine.app import session
from tiltlab.engine.app.check import check_file
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.parser import parse_procedure
from tiltlab.reports.render.write import write_all

ROOT = Path(__file__).resolve().parents[1].parent
Y125 = 1.8315487224227387  # `middle by 10 arcsec` gives y exactly 12.5 ug here (resolution-staircase.yaml)


def procedure(tmp_path: Path, step: str, dwell: str, keys: str, repeat: int) -> Path:
    tmp_path.mkdir(parents=True, exist_ok=True)
    proc = tmp_path / "p.yaml"
    proc.write_text(
        "tiltlab: 1\nprocedure: sequential\n"
        f"station: {ROOT / 'procedures' / 'stations' / 'paper.yaml'}\n"
        f"params: {{step: {step}, bound: 24 ug, dwell: {dwell}, settle: 3 s}}\n"
        "steps:\n  - start imu\n"
        f"  - move outer to 0 deg, inner to 0 deg, middle to {Y125} rad\n"
        f"  - measure: step middle by $step\n    axes: [y]\n    repeat: {repeat}\n{keys}  - stop imu\n",
        encoding="utf-8")
    return proc


def run(proc: Path, out: Path, seed: int) -> dict:
    session.start(str(proc), out=str(out), seed=seed, reports=False)
    (run_dir,) = list(out.iterdir())
    result = write_all(run_dir, plots=False)
    events = [json.loads(line) for line in (run_dir / "journal.jsonl").read_text().splitlines()]
    return {"result": result, "measurements": [e for e in events if e.get("event") == "measurement"],
            "station_time_s": events[-1]["t"] - events[0]["t"]}


def test_a_clear_step_stops_at_the_first_look_and_is_journalled(tmp_path):
    proc = procedure(tmp_path, "10 arcsec", "40 s", "    stop_when_decided: 0.999\n", 2)
    r = run(proc, tmp_path / "runs", seed=2)
    for m in r["measurements"]:
        a0, a1 = m["after"]
        assert a1 - a0 == pytest.approx(10.0, abs=1e-6)  # look 1 of 4 of a 40 s after window
        assert m["sequential"]["look"] == 1 and m["sequential"]["looks"] == 4
        assert m["sequential"]["dwell_s"] == 40.0 and m["sequential"]["confidence"] == 0.999
    for res in r["result"]["measurements"]:
        assert res["verdict"] == {"y": "resolved"}
        assert "look 1 of 4 (10 s of 40 s)" in res["notes"]["y"] and "at most 0.001" in res["notes"]["y"]


def test_without_the_option_the_window_is_the_dwell(tmp_path):
    r = run(procedure(tmp_path, "10 arcsec", "40 s", "", 1), tmp_path / "runs", seed=2)
    (m,) = r["measurements"]
    assert m["after"][1] - m["after"][0] == pytest.approx(40.0, abs=1e-6)
    assert "sequential" not in m


def test_check_gives_the_expected_and_the_longest_station_time(tmp_path):
    seq = check_file(str(procedure(tmp_path / "a", "10 arcsec", "40 s", "    stop_when_decided: 0.999\n", 2)))
    plain = check_file(str(procedure(tmp_path / "b", "10 arcsec", "40 s", "", 2)))
    assert seq.ok and plain.ok
    j = seq.to_json()
    assert j["duration_s"] == pytest.approx(plain.duration_s)  # the longest: every window its whole dwell
    first, second = (m["sequential"] for m in j["measurements"])
    # the second repeat continues the first step (the dead band's play taken up): its full 12.5 ug is
    # decided at the first look, 30 s of its 40 s after window saved; the first step loses r/2 of it
    # (7.5 ug against the criterion's 6.25 ug) and is decided later
    assert second["p_stop"][0] > 0.99 and second["expected_after_s"] == pytest.approx(10.0, abs=0.1)
    assert first["p_stop"][-1] > 0.2 and first["expected_after_s"] > 20.0
    saved = sum(40.0 - m["expected_after_s"] for m in (first, second))
    assert j["expected_duration_s"] == pytest.approx(plain.duration_s - saved)
    assert plain.to_json()["expected_duration_s"] == pytest.approx(plain.duration_s)


def test_confidence_must_be_a_probability(tmp_path):
    text = procedure(tmp_path, "10 arcsec", "40 s", "    stop_when_decided: 1.5\n", 1).read_text()
    with pytest.raises(DiagnosticError) as e:
        parse_procedure(text, "p.yaml")
    assert e.value.diagnostics[0].code == "E128"


def below_runs(tmp_path: Path, seeds, repeat: int) -> tuple[list, list, float]:
    # 3.2 arcsec ≈ 4 ug, below half the station's resolution (10 ug): with `approach` every repeat is a
    # first step that leaves the output where it was (max(0, |Δ| − r/2) = 0), so `resolved` is a wrong
    # verdict, whose probability the test states is at most 1 − P
    proc = procedure(tmp_path, "3.2 arcsec", "4 s", "    approach: true\n    stop_when_decided: 0.8\n", repeat)
    expected = check_file(str(proc)).to_json()["expected_duration_s"]
    verdicts, durations = [], []
    for seed in seeds:
        r = run(proc, tmp_path / f"runs{seed}", seed=seed)
        verdicts += [m["sequential"]["decided"]["y"] for m in r["measurements"]]
        durations.append(r["station_time_s"])
    return verdicts, durations, expected


def stated_rate_and_time_hold(verdicts: list, durations: list, expected: float, alpha: float) -> None:
    n = len(verdicts)
    margin = 2.0 * (alpha * (1 - alpha) / n) ** 0.5
    assert sum(v == "resolved" for v in verdicts) / n <= alpha + margin
    assert any(v == "unresolved" for v in verdicts)  # the test decides, and stops
    mean = sum(durations) / len(durations)
    assert abs(expected - mean) <= 0.15 * mean


def test_error_rate_and_expected_time_few_seeds(tmp_path):
    stated_rate_and_time_hold(*below_runs(tmp_path, seeds=(1, 2, 3), repeat=10), alpha=0.2)


@pytest.mark.slow
def test_error_rate_and_expected_time_many_seeds(tmp_path):
    stated_rate_and_time_hold(*below_runs(tmp_path, seeds=range(1, 25), repeat=10), alpha=0.2)


def test_check_text_prints_the_expected_beside_the_longest(tmp_path):
    from tiltlab.engine.cli.check import render_text

    seq = check_file(str(procedure(tmp_path / "a", "10 arcsec", "40 s", "    stop_when_decided: 0.999\n", 2)))
    text = render_text(seq)
    assert f"expected {seq.expected_duration_s:.1f} s with the sequential tests (stop_when_decided)" in text
    plain = check_file(str(procedure(tmp_path / "b", "10 arcsec", "40 s", "", 2)))
    assert "sequential tests" not in render_text(plain)


def test_check_warns_a_sequential_test_without_a_noise_model(tmp_path):
    station = (ROOT / "procedures" / "stations" / "paper.yaml").read_text(encoding="utf-8")
    lines = station.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("  noise:"))
    end = next(i for i in range(start + 1, len(lines)) if not lines[i].startswith("    "))
    (tmp_path / "quiet.yaml").write_text("\n".join(lines[:start] + lines[end:]) + "\n", encoding="utf-8")
    proc = procedure(tmp_path, "10 arcsec", "40 s", "    stop_when_decided: 0.999\n", 1)
    res = check_file(str(proc), str(tmp_path / "quiet.yaml"))
    assert [d.code for d in res.warnings].count("W467") == 1
    assert not [d for d in check_file(str(proc)).warnings if d.code == "W467"]
