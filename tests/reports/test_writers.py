"""result.json (schema tiltlab-result/1, docs/results.md), report.md, and reading samples fast."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tiltlab.reports.analysis.journal import read_run
from tiltlab.reports.analysis.result import SCHEMA, SCHEMA_VERSION, operator_name
from tiltlab.reports.analysis.samples import (
    SAMPLE_DTYPE,
    SamplesError,
    load_samples,
    parse_csv,
    write_bin,
)
from tiltlab.reports.render.write import write_all
from tiltlab.testing.synthetic_runs import (
    DEFAULT_PROCEDURE,
    SynthMeasurement,
    SynthRun,
    make_run,
)


def staircase(n=4, **kw) -> SynthRun:
    ms = [SynthMeasurement(expected_g={"x": e, "y": 0.0, "z": 0.0}, axes=("x",), step=2 + i)
          for i, e in enumerate([4e-6, 9e-6, 11e-6, 20e-6][:n])]
    return SynthRun(ms, noise_density=0.2e-6, resolution_g=10e-6, **kw)


def strict(text: str):
    def bad(name):
        raise ValueError(f"{name} in result.json")
    return json.loads(text, parse_constant=bad)


def test_result_json_has_the_external_contract(tmp_path):
    run = make_run(tmp_path / "run", staircase(seed=1))
    result = write_all(run, operator="J. Doe", plots=False)
    on_disk = strict((run / "result.json").read_text())
    assert on_disk == json.loads(json.dumps(result))
    assert (on_disk["schema"], on_disk["schema_version"]) == (SCHEMA, SCHEMA_VERSION) == ("tiltlab-result", 1)
    assert on_disk["status"] == "completed"
    m = on_disk["measurements"][2]
    for key in ("before_g", "after_g", "difference_g", "expected_g"):
        assert set(m[key]) == {"x", "y", "z"} and isinstance(m[key]["x"], float)
    assert m["difference_g"]["x"] == pytest.approx(m["after_g"]["x"] - m["before_g"]["x"], abs=1e-15)
    assert m["resolved"] == {"x": True}
    assert on_disk["measurements"][1]["resolved"] == {"x": False}
    assert on_disk["resolution_g"] == {"x": pytest.approx(11e-6)}
    assert on_disk["resolution"]["x"]["lower_g"] == pytest.approx(9e-6)
    assert on_disk["criterion"]["fraction"] == 0.5 and on_disk["criterion"]["k_sigma"] == 3.0


def test_header_carries_provenance(tmp_path, monkeypatch):
    run = make_run(tmp_path / "run", staircase(seed=2))
    monkeypatch.setenv("TILTLAB_OPERATOR", "from-env")
    h = write_all(run, plots=False)["header"]
    assert h["operator"] == "from-env"
    assert h["procedure"] == "synthetic" and h["title"] == "Synthetic run for the report tests"
    assert len(h["procedure_sha256"]) == 64 and h["procedure_copy_matches"] is True
    assert h["station"] == "synthetic" and h["simulated"] is True and h["seed"] == 2
    assert h["tiltlab_version"] == "0.1.0" and h["drivers"]["imu"]["version"] == "0.1.0"
    assert h["start_wall"].startswith("2026-12-12T07:00:00") and h["end_t"] > h["start_t"] == 0.0
    assert write_all(run, operator="option wins", plots=False)["header"]["operator"] == "option wins"
    md = (run / "report.md").read_text()
    for text in ("option wins", h["procedure_sha256"], "Seed | 2", "Status | completed", "synthetic"):
        assert text in md


def test_operator_falls_back_to_the_journal_then_user(tmp_path, monkeypatch):
    monkeypatch.delenv("TILTLAB_OPERATOR", raising=False)
    monkeypatch.setenv("USER", "unixname")
    run = read_run(make_run(tmp_path / "run", staircase(seed=3)))
    assert operator_name(None, run) == "unixname"
    monkeypatch.setenv("TILTLAB_OPERATOR", "whoever regenerates")
    assert operator_name(None, run) == "whoever regenerates"
    run.starts[0]["operator"] = "recorded"  # who ran it, as the journal says, wins over the environment
    assert operator_name(None, run) == "recorded"
    assert operator_name("option", run) == "option"


def test_an_aborted_run_is_marked_and_keeps_its_measurements(tmp_path):
    run = make_run(tmp_path / "run", staircase(seed=4, cut_after=60.0))
    result = write_all(run, plots=False)
    assert result["status"] == "faulted"
    assert len(result["measurements"]) == 2
    assert result["incomplete_measurements"] and result["faults"][0]["reason"] == "table: synthetic fault"
    run_line = next(ln for ln in result["summary"] if "complete" in ln)  # after the per-axis lines
    assert "did NOT complete" in run_line and "2 measurement(s) completed" in run_line
    md = (run / "report.md").read_text()
    assert "**This run did not complete (status: faulted).**" in md
    assert "## Cut off" in md and "## Faults" in md


def test_markdown_escapes_procedure_text(tmp_path):
    text = DEFAULT_PROCEDURE.replace("title: Synthetic run for the report tests",
                                     "title: \"<script>alert('x')</script> | pipe\"")
    run = make_run(tmp_path / "run", staircase(seed=5, procedure_text=text))
    write_all(run, plots=False)
    md = (run / "report.md").read_text()
    assert "<script>" not in md
    assert "&lt;script&gt;" in md and "\\| pipe" in md


def test_samples_bin_is_used_when_it_agrees_with_the_csv(tmp_path):
    run = make_run(tmp_path / "run", staircase(seed=6, write_bin=True))
    s = load_samples(run)
    assert s.source == "samples.bin" and not s.notes
    csv = parse_csv(run / "samples.csv")
    assert len(s) == csv.shape[0]
    assert np.allclose(np.asarray(s.accel), csv[:, 2:5], rtol=1e-9, atol=0)
    # The CSV grew (a resume appended to it) but the side file did not: the CSV wins, with a note.
    with open(run / "samples.csv", "a") as f:
        f.write(f"{len(s)},{float(s.t[-1]) + 0.005:.6f},0.1,0.2,-0.9,25.000\n")
    s2 = load_samples(run)
    assert s2.source == "samples.csv" and len(s2) == len(s) + 1 and "does not end where" in s2.notes[0]


def test_csv_torn_last_line_is_dropped_and_a_bad_line_is_named(tmp_path):
    run = make_run(tmp_path / "run", staircase(n=1, seed=7, sample_format="csv"))
    n = parse_csv(run / "samples.csv").shape[0]
    with open(run / "samples.csv", "a") as f:
        f.write("99999,1.0,0.00")  # killed mid-write
    assert parse_csv(run / "samples.csv").shape[0] == n
    lines = (run / "samples.csv").read_text().splitlines()
    lines[5] = "5,0.025000,abc,0,0,25"
    (run / "samples.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(SamplesError, match=r"samples.csv:6: not a sample row"):
        parse_csv(run / "samples.csv")
    (run / "samples.csv").write_text("time,x\n1,2\n")
    with pytest.raises(SamplesError, match="expected the header"):
        parse_csv(run / "samples.csv")


def test_csv_parses_in_chunks_like_in_one(tmp_path):
    run = make_run(tmp_path / "run", staircase(n=2, seed=8, sample_format="csv"))
    whole = parse_csv(run / "samples.csv")
    small = parse_csv(run / "samples.csv", chunk_bytes=4096)
    assert np.array_equal(whole, small)


def test_a_large_csv_gets_a_side_file_for_the_next_report(tmp_path, monkeypatch):
    import tiltlab.reports.analysis.samples as S

    monkeypatch.setattr(S, "CACHE_MIN_ROWS", 100)
    run = make_run(tmp_path / "run", staircase(n=1, seed=9, sample_format="csv"))
    assert not (run / "samples.bin").exists()
    first = load_samples(run, cache=True)
    assert first.source == "samples.csv" and (run / "samples.bin").exists()
    again = load_samples(run, cache=True)
    assert again.source == "samples.bin" and np.array_equal(np.asarray(again.t), np.asarray(first.t))


def test_samples_rec_is_read_as_a_memory_map_with_int64_seq(tmp_path):
    run = make_run(tmp_path / "run", staircase(n=1, seed=14))
    s = load_samples(run)
    assert s.source == "samples.rec" and not s.notes and s.seq.dtype == np.int64
    assert isinstance(s.t.base, np.memmap) or isinstance(s.t, np.memmap)  # nothing parsed or copied
    raw = np.fromfile(run / "samples.rec", dtype=SAMPLE_DTYPE, offset=128)
    assert np.array_equal(s.seq, raw["seq"]) and np.array_equal(s.t, raw["t_s"])
    assert np.array_equal(s.accel, np.column_stack([raw["ax_g"], raw["ay_g"], raw["az_g"]]))
    # a folder holding both (an export into it): samples.rec is the record
    (run / "samples.csv").write_text("seq,t_s,ax_g,ay_g,az_g,temp_degC\n")
    assert load_samples(run).source == "samples.rec"


def test_an_older_folder_with_only_samples_csv_reports_as_before(tmp_path):
    rec = write_all(make_run(tmp_path / "rec", staircase(seed=15)), plots=False)
    csv = write_all(make_run(tmp_path / "csv", staircase(seed=15, sample_format="csv")), plots=False)
    assert rec["samples"]["source"] == "samples.rec" and csv["samples"]["source"] == "samples.csv"
    assert [m["verdict"] for m in rec["measurements"]] == [m["verdict"] for m in csv["measurements"]]
    for a, b in zip(rec["measurements"], csv["measurements"]):  # the CSV holds 10 digits of the same data
        assert a["after_g"]["x"] == pytest.approx(b["after_g"]["x"], rel=1e-8, abs=1e-12)


def test_write_bin_round_trip(tmp_path):
    m = np.arange(24, dtype=float).reshape(4, 6)
    write_bin(tmp_path, m)
    assert (tmp_path / "samples.bin").stat().st_size == 4 * 48
    raw = np.fromfile(tmp_path / "samples.bin", dtype="<f8").reshape(-1, 6)
    assert np.array_equal(raw, m)


def test_imu_link_losses_are_noted(tmp_path):
    spec = staircase(n=1, seed=10, extra_events=[{"t": 3.0, "event": "imu_counters", "bad_checksum": 2,
                                                  "dropped": 5, "skipped_bytes": 0}])
    result = write_all(make_run(tmp_path / "run", spec), plots=False)
    assert result["samples"]["imu_counters"] == {"bad_checksum": 2, "dropped": 5, "skipped_bytes": 0}
    assert any("bad checksum 2, dropped 5" in n for n in result["notes"])


def test_repeats_are_also_laid_out_as_the_papers_tables(tmp_path):
    ms = [SynthMeasurement(expected_g={"x": 15e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2, repeat=r,
                           label="alpha=0.1") for r in (1, 2, 3)]
    result = write_all(make_run(tmp_path / "run", SynthRun(ms, noise_density=0.2e-6, seed=11)), plots=False)
    md = (tmp_path / "run" / "report.md").read_text()
    assert "## In the paper's layout" in md and "**alpha=0.1 (outer = 0°, middle = 90°, inner = 0°)**" in md
    m = result["measurements"][1]
    row = f"| 2 | {m['before_g']['x']:+.9f} | {m['after_g']['x']:+.9f} | {m['before_g']['x'] - m['after_g']['x']:+.9f} |"
    assert row in md
    html = (tmp_path / "run" / "report.html").read_text()
    assert 'class="paper"' in html


def test_a_run_folder_missing_its_copies_and_samples_still_reports(tmp_path):
    run = make_run(tmp_path / "run", staircase(n=2, seed=12))
    (run / "station.yaml").unlink()
    (run / "procedure.yaml").write_text("title: [unclosed\n")
    (run / "samples.rec").unlink()
    result = write_all(run, plots=True)
    assert result["header"]["procedure"] == "synthetic" and result["header"]["title"] is None
    assert [m["verdict"]["x"] for m in result["measurements"]] == ["no-data", "no-data"]
    assert any("samples.rec is missing" in n for n in result["notes"])
    html = (run / "report.html").read_text()
    assert "station file of the run does not load" in html


def test_a_hardware_run_gets_no_seed_and_no_comparison_with_the_configured_resolution(tmp_path):
    run = make_run(tmp_path / "run", staircase(seed=13))
    lines = (run / "journal.jsonl").read_text().splitlines()
    first = json.loads(lines[0])
    first["drivers"] = {"table": {"name": "modbus_table.ModbusTurntable", "version": "1"},
                        "imu": {"name": "serial_imu.SerialImu", "version": "1"}}
    (run / "journal.jsonl").write_text("\n".join([json.dumps(first)] + lines[1:]) + "\n")
    result = write_all(run, plots=False)
    assert result["header"]["simulated"] is False
    assert result["resolution"]["x"]["configured_g"] is None
    assert "simulated IMU" not in " ".join(result["summary"])
    assert "| Seed |" not in (run / "report.md").read_text()


def test_failed_expectations_and_assertions_are_in_the_summary(tmp_path):
    """A customer reads the Summary, not the Checks section further down: a failed `expect` (the run
    goes on) and a failed `assert` (it stops) are sentences there, in result.json and both reports."""
    checks = [
        {"t": 0.5, "event": "check", "step": 2, "line": 9, "hard": False, "passed": True,
         "text": "imu.z < -0.9 g", "message": "z should point down"},
        {"t": 0.6, "event": "check", "step": 2, "line": 11, "hard": False, "passed": False,
         "text": "imu.y > 0 g", "message": "y should be positive"},
        {"t": 0.7, "event": "check", "step": 2, "line": 12, "hard": True, "passed": False,
         "text": "abs(imu.x) < 1 mg", "message": ""},
    ]
    run = make_run(tmp_path / "run", staircase(n=1, seed=1, extra_events=checks))
    result = write_all(run, plots=False)
    expect = "1 of 2 expectations failed: line 11, y should be positive."
    assertion = "The assertion failed: line 12, abs(imu.x) < 1 mg was false. The failed assertion stopped the run."
    assert expect in result["summary"] and assertion in result["summary"]
    md = (run / "report.md").read_text()
    summary_md = md.split("## Summary", 1)[1].split("\n## ", 1)[0]
    assert expect in summary_md and assertion.replace("<", "&lt;") in summary_md  # Markdown escapes raw HTML
    html = (run / "report.html").read_text()
    summary_html = html.split('id="summary"', 1)[1].split("</div>", 1)[0]
    assert expect in summary_html and "abs(imu.x) &lt; 1 mg was false" in summary_html


def test_expectations_that_held_are_one_sentence(tmp_path):
    checks = [{"t": 0.5 + i / 10, "event": "check", "step": 2, "line": 9, "hard": False, "passed": True,
               "text": "imu.z < -0.9 g", "message": ""} for i in range(3)]
    result = write_all(make_run(tmp_path / "run", staircase(n=1, seed=1, extra_events=checks)), plots=False)
    assert "All 3 expectations held." in result["summary"]
    assert not any("assertion" in s for s in result["summary"])


def test_the_summary_says_which_readings_could_not_test_the_criterion(tmp_path):
    """"0 of 2 met the criterion" alone reads as two failures; a second-order increment (the paper's
    steps 5 and 7) cannot test it at all, and the summary says so: why in the axis's own line first,
    how many in the count (not the reason a second time)."""
    ms = [SynthMeasurement(expected_g={"x": e, "y": 0.0, "z": 0.0}, axes=("x",), step=2 + i)
          for i, e in enumerate([9e-11, 20e-6])]
    result = write_all(make_run(tmp_path / "run", SynthRun(ms, noise_density=0.2e-6, seed=1)), plots=False)
    # the second-order step was tested too: the line must not say every step tested was resolved
    assert result["summary"][0] == "x: resolution ≤ 20 µg (smaller steps tested gave no definite failure; no lower limit)"
    assert result["summary"][-1] == ("1 of 2 measured axis readings met the 50 % criterion at the 3σ confidence "
                                     "bound; 1 of them could not test it.")
    ms = [SynthMeasurement(expected_g={"x": 9e-11, "y": 0.0, "z": 0.0}, axes=("x",), step=2)]
    result = write_all(make_run(tmp_path / "run2", SynthRun(ms, noise_density=0.2e-6, seed=1)), plots=False)
    assert result["summary"][0] == "x: no resolution: its step had a second-order (near-zero) increment at its pose"
    assert result["summary"][-1].endswith("; all of them could not test it.")


def test_the_live_pages_tail_is_the_same_samples_in_both_formats(tmp_path):
    from tiltlab.reports.analysis.samples import tail_samples

    rec = load_samples(make_run(tmp_path / "rec", staircase(n=2, seed=16)))
    for run in (tmp_path / "rec", make_run(tmp_path / "csv", staircase(n=2, seed=16, sample_format="csv"))):
        tail = tail_samples(run, 20.0, chunk=4096)  # the CSV is read back from its end, 4 KiB at a time
        assert float(tail.t[0]) < 20.0  # from before t0 on (the CSV: from a block boundary before it)
        i, j = int(np.searchsorted(tail.t, 20.0)), int(np.searchsorted(rec.t, 20.0))
        assert len(tail) - i == len(rec) - j > 1000
        assert np.array_equal(np.asarray(tail.seq[i:]), np.asarray(rec.seq[j:]))
        assert np.allclose(np.asarray(tail.accel[i:]), np.asarray(rec.accel[j:]), rtol=1e-9, atol=0)


def test_a_run_whose_disk_refused_samples_says_so_in_every_report(tmp_path):
    """The run's own summary lists what a full disk refused; the reports, written after it when
    space came back, say it too: a report that counts only the samples on disk reads as complete."""
    run = make_run(tmp_path / "run", staircase(seed=3))
    journal = run / "journal.jsonl"
    lines = journal.read_text().splitlines()
    end = json.loads(lines[-1])
    assert end["event"] == "run_end"
    end["samples_not_written"] = 200
    journal.write_text("\n".join(lines[:-1] + [json.dumps(end)]) + "\n")
    result = write_all(run, plots=False)
    assert result["samples"]["not_written"] == 200
    assert any("NOT complete" in line and "200 sample(s)" in line for line in result["summary"])
    md = (run / "report.md").read_text()
    assert "200 sample(s) received were NOT written" in md
    assert "200 sample(s) received were NOT written" in (run / "report.html").read_text()


def test_a_complete_record_reports_no_sample_as_not_written(tmp_path):
    result = write_all(make_run(tmp_path / "run", staircase(seed=3)), plots=False)
    assert result["samples"]["not_written"] == 0
    assert not any("NOT complete" in line for line in result["summary"])
