"""A disk that fills up during a run (issue 9 item 22): the record keeps whole lines only, no
half-written report is left behind, and the run says exactly what it kept and what it lost.

The disk is real: a 64 KiB tmpfs mounted in a private mount namespace (`unshare -rm`, which needs
no root where user namespaces are enabled), so every write fails exactly as on a full disk (short
writes, then ENOSPC). Where such a namespace cannot be made, the tests are skipped; the /dev/full
test in tests/test_faults.py still runs.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from runtime_helpers import write_procedure


def _can_mount_tmpfs(where) -> bool:
    if shutil.which("unshare") is None:
        return False
    r = subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs {where}"],
                       capture_output=True)
    return r.returncode == 0


@pytest.fixture
def small_disk(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    if not _can_mount_tmpfs(disk):
        pytest.skip("cannot mount a tmpfs in a private mount namespace here (unshare -rm)")
    return disk


def in_small_disk(disk, script: str, keep, timeout=120) -> None:
    """Run the shell `script` with a fresh 64 KiB tmpfs on `disk`, then copy what it left to `keep`
    (the mount goes away with the namespace)."""
    keep.mkdir()
    full = f"mount -t tmpfs -o size=64k tmpfs {disk} && ( {script} ); cp -a {disk}/. {keep}/"
    env = dict(os.environ, COLUMNS="400", PYTHONUNBUFFERED="1", TILTLAB_REPORT_PLOTS="0")
    subprocess.run(["unshare", "-rm", "sh", "-c", full], timeout=timeout, env=env, check=True)


def test_a_run_that_fills_the_disk_says_exactly_what_it_kept(tmp_path, small_disk):
    from tiltlab.engine.record.run_folder import (
        describe_kept,
        read_samples,
        scan_journal,
    )

    proc = write_procedure(tmp_path, "  - start imu\n  - wait 30 s\n  - home\n", name="full")
    keep = tmp_path / "kept"
    # the history database lives off the small disk: its writer thread would otherwise take and give
    # back pages while the samples fill the disk, and the room left for the reports would vary by run
    in_small_disk(small_disk, f"TILTLAB_DB={tmp_path}/history.sqlite {sys.executable} -m tiltlab.engine.cli.entry "
                              f"run {proc} --out {small_disk}/runs > {tmp_path}/stdout 2> {tmp_path}/stderr; "
                              f"echo $? > {tmp_path}/rc", keep)
    out, err = (tmp_path / "stdout").read_text(), (tmp_path / "stderr").read_text()
    assert (tmp_path / "rc").read_text().strip() == "1", out + err
    assert "Traceback" not in err
    assert "record is complete" not in out + err  # it is not, and the run used to say it was
    assert "the run's record is NOT complete (see NOT RECORDED)" in err
    (run_dir,) = [p for p in (keep / "runs").iterdir() if p.is_dir()]  # (runs/ may also hold the history)
    assert not list(run_dir.glob("*.tmp"))  # no 0-byte result.json.tmp beside the missing result.json
    # the journal holds whole events only, and the summary says exactly how many and which was last
    events, good_end, damage = scan_journal(run_dir / "journal.jsonl")
    assert damage is None and good_end == (run_dir / "journal.jsonl").stat().st_size
    kept = describe_kept(run_dir)
    for line in kept:  # the record's files as the summary saw them (the reports come after it)
        if line.startswith(("journal.jsonl", "samples.rec")):
            assert f"│ KEPT                │ {line}" in out, (line, out)
    assert not (run_dir / "samples.csv").exists()  # one sample file: samples.rec
    s = read_samples(run_dir / "samples.rec")
    # whole records only: the block the disk refused was cut back to the last whole record
    assert ((run_dir / "samples.rec").stat().st_size - 128) % 48 == 0
    assert f"samples.rec: {len(s['seq'])} sample(s), the last at t {s['t'][-1]:.3f} s" in kept
    not_written = [ln for ln in out.splitlines() if "NOT RECORDED" in ln and "samples.rec:" in ln]
    assert len(not_written) == 1 and "sample(s) received and not written" in not_written[0]
    fault = next(e for e in events if e["event"] == "fault")
    assert fault["reason"] == "cannot write samples.rec: No space left on device"
    end = events[-1]
    if end["event"] == "run_end":  # what fits in the journal's last page still gets written
        assert end["samples"] - end["samples_not_written"] == len(s["seq"])


def test_a_journal_on_a_full_disk_never_holds_a_torn_line(tmp_path, small_disk):
    """Events of 2 KiB into a journal until the disk refuses one: the write that fails part-way (a
    short write into the last free page, then ENOSPC) is cut back and the event is listed as lost."""
    keep = tmp_path / "kept"
    code = ("import json, os, sys\n"
            "from tiltlab.engine.record.run_folder import Journal\n"
            f"j = Journal('{small_disk}/journal.jsonl')\n"
            "n = 0\n"
            "while True:\n"
            "    try:\n"
            "        j.write('log', float(n), step=0, line=0, message='x' * 2000)\n"
            "        n += 1\n"
            "    except OSError as e:\n"
            "        break\n"
            f"json.dump({{'written': n, 'lost': j.lost, 'error': j.error}}, open('{tmp_path}/r.json', 'w'))\n")
    in_small_disk(small_disk, f"{sys.executable} -c \"{code}\"", keep)
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["lost"] == ["log"] and r["error"] == "No space left on device"
    data = (keep / "journal.jsonl").read_bytes()
    lines = data.split(b"\n")
    assert lines[-1] == b""  # ends with a whole line
    assert len(lines) - 1 == r["written"] > 10
    assert all(json.loads(ln)["message"] == "x" * 2000 for ln in lines[:-1])
