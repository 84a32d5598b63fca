"""The measure options on the simulated station (real dead-band physics, drivers/sim/imu.py): without
`approach` forward repeats continue the first step and pass in full; with it every repeat is a first
step (output change Δ − r/2); the before-after-back design journals a third window after an excursion
back to the start pose and its estimate is the first step's."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tiltlab.engine.app import session
from tiltlab.reports.render.write import write_all

ROOT = Path(__file__).resolve().parents[1].parent
Y125 = 1.8315487224227387  # `middle by 10 arcsec` gives y exactly 12.5 ug here (resolution-staircase.yaml)


def run(tmp_path: Path, keys: str, repeat: int = 3) -> dict:
    tmp_path.mkdir(parents=True, exist_ok=True)
    proc = tmp_path / "p.yaml"
    proc.write_text(
        "tiltlab: 1\nprocedure: options\n"
        f"station: {ROOT / 'procedures' / 'stations' / 'paper.yaml'}\n"
        "params: {step: 10 arcsec, bound: 24 ug, dwell: 10 s, settle: 3 s}\n"
        "steps:\n  - start imu\n"
        f"  - move outer to 0 deg, inner to 0 deg, middle to {Y125} rad\n"
        f"  - measure: step middle by $step\n    axes: [y]\n    repeat: {repeat}\n{keys}  - stop imu\n",
        encoding="utf-8")
    out = tmp_path / "runs"
    session.start(str(proc), out=str(out), seed=2, reports=False)
    (run_dir,) = list(out.iterdir())
    result = write_all(run_dir, plots=False)
    events = [json.loads(line) for line in (run_dir / "journal.jsonl").read_text().splitlines()]
    return {"result": result, "events": events}


def diffs(r):
    return [m["difference_g"]["y"] * 1e6 for m in r["result"]["measurements"]]


def test_forward_repeats_continue_and_approach_makes_each_a_first_step(tmp_path):
    plain = run(tmp_path / "a", "")
    d = diffs(plain)
    assert d[0] == pytest.approx(7.5, abs=1.5) and all(v == pytest.approx(12.5, abs=1.5) for v in d[1:])
    assert [m["history"]["y"] for m in plain["result"]["measurements"]] == ["first-step", "continuation", "continuation"]
    notes = [m["notes"].get("y", "") for m in plain["result"]["measurements"]]
    assert "dead band" not in notes[0] and all("dead band: a continuation" in n for n in notes[1:])
    words = " ".join(plain["result"]["summary"])
    assert "2 measured axis readings followed a continuation of the last motion on the dead band" in words
    approached = run(tmp_path / "b", "    approach: true\n")
    assert all(v == pytest.approx(7.5, abs=1.5) for v in diffs(approached))
    assert {m["history"]["y"] for m in approached["result"]["measurements"]} == {"first-step"}
    ev = [e for e in approached["events"] if e["event"] == "measurement"]
    assert all(e["approach_deg"] == {"middle": pytest.approx(0.2)} for e in ev)


def test_the_back_design_journals_a_third_window_and_cancels_the_reference(tmp_path):
    r = run(tmp_path, "    approach: true\n    design: before-after-back\n", repeat=2)
    ms = r["result"]["measurements"]
    assert all(m["design"] == "before-after-back" for m in ms)
    for m in ms:
        w = m["windows"]
        assert w["before"]["t1"] < w["after"]["t0"] < w["after"]["t1"] < w["back"]["t0"]
        w1, _, w2 = (-m["weights"][0], m["weights"][1], -m["weights"][2])
        assert w1 + w2 == pytest.approx(1.0)
        ref = w1 * m["before_g"]["y"] + w2 * m["back_g"]["y"]
        assert m["difference_g"]["y"] == pytest.approx(m["after_g"]["y"] - ref, abs=1e-12)
        # the back window reads the start input again: the play was re-centred there
        assert m["back_g"]["y"] == pytest.approx(m["before_g"]["y"], abs=1.5e-6)
    assert all(v == pytest.approx(7.5, abs=1.5) for v in diffs(r))
    phases = [e["phase"] for e in r["events"] if e["event"] == "window"]
    assert phases == ["before", "after", "back"] * 2
    # the second repeat needs no approach: the first's back window followed an excursion at this pose
    ev = [e for e in r["events"] if e["event"] == "measurement"]
    assert "approach_deg" in ev[0] and "approach_deg" not in ev[1]
    assert all(m["sigma_source"]["y"] == "model" for m in ms)
    assert "2 measurements used the before-after-back design" in " ".join(r["result"]["summary"])


def test_spread_starts_each_repeat_at_its_own_offset_over_the_spread(tmp_path):
    # `spread: A` with `repeat: n`: repeat i starts at the first repeat's pose plus (i − 1)/n · A along
    # the step, so the starts cover A evenly (an undithered output's bias averages out, docs/dsl.md)
    r = run(tmp_path, "    approach: true\n    spread: 6 arcsec\n", repeat=3)
    ev = [e for e in r["events"] if e["event"] == "measurement"]
    middles = [e["pose_deg"]["middle"] for e in ev]
    assert [3600 * (m - middles[0]) for m in middles] == pytest.approx([0.0, 2.0, 4.0], abs=1e-6)
    assert all(e["spread_deg"] == pytest.approx(6 / 3600) for e in ev)
    assert {m["history"]["y"] for m in r["result"]["measurements"]} == {"first-step"}
    assert all(v == pytest.approx(7.5, abs=1.5) for v in diffs(r))
