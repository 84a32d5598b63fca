"""`tiltlab plan`: the file it writes is a procedure `tiltlab check` accepts, its JSON has the keys the
issue gives, its header carries the operating characteristic, and bad input is one clear error."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "procedures" / "stations" / "paper.yaml")


def tiltlab(*args, cwd=None):
    r = subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", *args], capture_output=True, text=True,
                       timeout=300, cwd=cwd)
    assert "Traceback" not in r.stdout + r.stderr, r.stderr
    return r


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "plan.yaml"
    r = tiltlab("plan", "--station", PAPER, "--resolution", "10ug", "-o", str(out), "--format", "json")
    assert r.returncode == 0, r.stderr
    return out, json.loads(r.stdout)


def test_the_written_plan_passes_check_without_a_warning(planned):
    out, _ = planned
    r = tiltlab("check", str(out))
    assert r.returncode == 0, r.stderr
    assert "0 errors, 0 warnings" in r.stderr


def test_the_json_has_the_issues_keys_and_the_checks_station_time(planned):
    out, j = planned
    assert set(j) == {"procedure", "station_time_s", "expected_station_time_s", "axes"}
    assert j["procedure"] == str(out)
    assert list(j["axes"]) == ["x", "y", "z"]
    check = json.loads(tiltlab("check", str(out), "--format", "json").stdout)
    assert math.isclose(j["station_time_s"], check["duration_s"])
    assert math.isclose(j["expected_station_time_s"], check["expected_duration_s"])
    for axis, a in j["axes"].items():
        assert set(a) == {"p_bracket", "rungs_g", "poses_deg", "dwell_s", "repeats", "stop_when_decided", "oc"}
        assert len(a["stop_when_decided"]) == 4
        assert a["rungs_g"] == sorted(a["rungs_g"]) and len(a["rungs_g"]) == 4
        assert len(a["poses_deg"]) == len(a["dwell_s"]) == len(a["repeats"]) == 4
        for p in a["oc"]:
            assert set(p) == {"true_g", "p_bracket", "p_resolved"} and len(p["p_resolved"]) == 4
        asked = [p for p in a["oc"] if math.isclose(p["true_g"], 10e-6)]
        assert len(asked) == 1 and asked[0]["p_bracket"] == a["p_bracket"] >= 0.95
        # the rungs are the file's: each measure of this axis has the rung as its exact increment
        ms = [m for m in check["measurements"] if axis in m["axes"]]
        assert sorted({round(abs(m["increments_g"][axis]), 15) for m in ms}) == [round(e, 15) for e in a["rungs_g"]]
        assert [m["dwell_s"] for m in ms if m["repeat"] == 1] == a["dwell_s"]


def test_the_header_carries_the_characteristic_and_each_number_its_reason(planned):
    out, j = planned
    text = out.read_text(encoding="utf-8")
    header = text.split("tiltlab: 1", 1)[0]
    assert "p_bracket" in header and "<- asked" in header
    asked = [line for line in header.splitlines() if "<- asked" in line]
    assert len(asked) == 3
    for line, (axis, a) in zip(asked, j["axes"].items()):
        assert f"{a['p_bracket']:.4f}" in line
    # every dwell has its σ and its probability beside it
    dwells = re.findall(r"^    dwell: (\d+) s    # σ .+ P (\d\.\d{4})$", text, re.M)
    assert len(dwells) == 8


def test_a_forced_design_is_the_design_of_every_measure(tmp_path):
    out = tmp_path / "ba.yaml"
    r = tiltlab("plan", "--station", PAPER, "--resolution", "10ug", "--axes", "z", "--design", "before-after",
                "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert set(re.findall(r"^    design: (\S+)$", out.read_text(), re.M)) == {"before-after"}
    assert tiltlab("check", str(out)).returncode == 0


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_over_the_budget_is_an_error_and_within_it_is_not(tmp_path):
    r = tiltlab("plan", "--station", PAPER, "--resolution", "10ug", "--budget", "10 min", "-o", str(tmp_path / "a.yaml"))
    assert r.returncode == 1 and "over the budget" in r.stderr
    r = tiltlab("plan", "--station", PAPER, "--resolution", "10ug", "--budget", "1 h", "-o", str(tmp_path / "b.yaml"))
    assert r.returncode == 0, r.stderr


def _bad_station(tmp_path):
    text = Path(PAPER).read_text(encoding="utf-8").replace("rate: 200 Hz", "rate: 200")
    path = tmp_path / "bad-station.yaml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def _station_without_noise(tmp_path):
    text = Path(PAPER).read_text(encoding="utf-8")
    start = text.index("  noise:")
    path = tmp_path / "no-noise.yaml"
    path.write_text(text[:start] + text[text.index("  sim:", start):], encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("args, says", [
    (["--axes", "x,w"], "unknown axis 'w'"),
    (["--resolution", "10"], "missing unit"),
    (["--resolution", "10 deg"], "expected acceleration"),
    (["--confidence", "1.2"], "between 0 and 1"),
    (["--station", "does-not-exist.yaml"], "file not found"),
    (["--station", "BAD"], "bad-station.yaml:"),
    (["--station", "NONOISE"], "imu.noise gives no noise model for x, y, z"),
    (["-o", "plan.txt"], "a procedure file is named *.yaml"),
])
def test_bad_input_is_one_clear_error_and_exit_1(tmp_path, args, says):
    args = [_bad_station(tmp_path) if a == "BAD" else _station_without_noise(tmp_path) if a == "NONOISE"
            else str(tmp_path / a) if a == "plan.txt" else a for a in args]
    base = {"--station": PAPER, "--resolution": "10ug", "-o": str(tmp_path / "p.yaml")}
    for k in list(base):
        if k in args:
            del base[k]
    r = tiltlab("plan", *[x for kv in base.items() for x in kv], *args)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert says in r.stderr
    assert not (tmp_path / "p.yaml").exists() and not (tmp_path / "plan.txt").exists()
