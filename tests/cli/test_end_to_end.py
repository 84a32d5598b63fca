"""End to end, as a user runs it: `tiltlab check` → `tiltlab run` → `tiltlab report` on the shipped
procedures and the paper's simulated station, through the real CLI entry point.

The observed differences are compared with what the station *should* show, derived here from the
model and the simulator's documented semantics (docs/stations.md, "Simulated drivers"):

- the triad's noise-free input at a commanded pose is `model.reading`;
- its resolution dead band is a play of width r on each axis: a table move whose peak rate exceeds
  `breakaway_rate` re-centres it (output = input) and keeps it re-centred until the move is in
  position and its ringing has died out; any slower move drags the output along at the band's edge;
- the output is `diag(1 + s)·(I + M)·play + bias(T) + drift + white noise`.

So the expectation of a difference is `G·(y_after − y_before)` plus the bias's temperature term,
and its spread is the white noise of the two windows plus the Gauss–Markov drift between them,
both computed from the station file. Two effects are bounded rather than modelled, from the station
file too: the ringing after a *slow* move (one that does not re-centre the play) can push the play by
at most the ringing's amplitude, `g·min(overshoot·|move|, max_overshoot)`; so can a measurement's own
step. Everything else must agree within 4σ (the seeds are fixed, so the test is deterministic).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from tiltlab.drivers.sim.imu import ImuSimParams
from tiltlab.drivers.sim.table import TableSimParams
from tiltlab.engine.cli.main import main
from tiltlab.engine.model.gimbal import increment, reading
from tiltlab.engine.model.station import load_station
from tiltlab.reports.analysis.samples import SAMPLE_DTYPE

REPO = Path(__file__).resolve().parents[2]
PROCEDURES = REPO / "procedures"
STATION = PROCEDURES / "stations" / "paper.yaml"
FRAMES = ("outer", "middle", "inner")
AXES = ("x", "y", "z")
DEG = math.pi / 180.0
K = 4.0  # sigmas of agreement (deterministic seeds: this is not a flakiness margin)


def cli(*args: str):
    r = CliRunner().invoke(main, list(args), catch_exceptions=False)
    return r


def run_procedure(out: Path, name: str, seed: int = 0) -> Path:
    r = cli("run", str(PROCEDURES / name), "--out", str(out), "--seed", str(seed))
    assert r.exit_code == 0, r.output
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]
    return run_dir


@pytest.fixture(scope="module")
def xy_run(tmp_path_factory) -> Path:
    """One run of the shipped x/y procedure (20 min of station time, a few seconds here), shared."""
    return run_procedure(tmp_path_factory.mktemp("xy"), "paper-xy-resolution.yaml")


def journal(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "journal.jsonl").read_text().splitlines()]


# -- the expectation -----------------------------------------------------------------------------

def peak_rate(gimbal, d: float) -> float:
    """Peak rate of a move of d from rest on a trapezoidal profile (triangular when short)."""
    return min(gimbal.max_rate, math.sqrt(gimbal.max_accel * abs(d)))


def gm_drift_sigma(sigma: float, tau: float, before: tuple, after: tuple, n: int = 400) -> float:
    """σ of (mean over `after` − mean over `before`) of a Gauss–Markov process (cov σ²·e^(−|Δt|/τ))."""
    tb = np.linspace(*before, n)
    ta = np.linspace(*after, n)

    def cov(u, v):
        return sigma ** 2 * np.exp(-np.abs(u[:, None] - v[None, :]) / tau).mean()

    return math.sqrt(max(cov(tb, tb) + cov(ta, ta) - 2.0 * cov(tb, ta), 0.0))


def predict(run_dir: Path) -> dict[int, dict]:
    """Per measurement id, in g: predicted difference `diff` (3,), the play's share of it `play` (3,),
    its σ and the allowance for ringing pushes (scalars), and the model's exact `increment` (3,)."""
    station = load_station(run_dir / "station.yaml")
    geom = station.geometry
    imu = ImuSimParams.from_station(station)
    tsim = TableSimParams.from_station(station)
    half = station.imu_resolution / 2.0
    gain = np.diag(1.0 + imu.scale_factor) @ (np.eye(3) + imu.misalignment)
    sample_sigma = imu.density * math.sqrt(imu.rate / 2.0)

    pose = np.zeros(3)
    y = None  # the play's output (noise-free input units); None until the IMU starts
    allow = 0.0  # bound on the ringing pushes since the play was last re-centred
    states = []  # (t, y, allow) after each command
    pending: dict[int, float] = {}  # frame -> new setpoint of the current multi-frame command
    t_pending = None
    events = journal(run_dir)

    def apply(t):
        nonlocal pose, y, allow
        new = pose.copy()
        for i, v in pending.items():
            new[i] = v
        d = new - pose
        fast = any(peak_rate(station.gimbals[i], d[i]) > imu.breakaway_rate for i in range(3) if d[i] != 0.0)
        pose = new
        if y is None:
            return
        x = reading(geom, pose)
        if fast:
            y, allow = x.copy(), 0.0
        else:
            y = np.clip(y, x - half, x + half)
            allow += min(tsim.overshoot * float(np.abs(d).max()), tsim.max_overshoot)  # rad -> g below
        states.append((t, y.copy(), allow))

    for ev in events:
        if ev["event"] == "command" and ev["command"] in ("move_to", "move_by"):
            if t_pending is not None and ev["t"] != t_pending:
                apply(t_pending)
                pending.clear()
            i = FRAMES.index(ev["args"]["frame"])
            base = pending.get(i, pose[i])
            pending[i] = (ev["args"]["angle_deg"] * DEG if ev["command"] == "move_to"
                          else base + ev["args"]["delta_deg"] * DEG)
            t_pending = ev["t"]
        elif ev["event"] == "command" and ev["command"] == "imu_start":
            if pending:
                apply(t_pending)
                pending.clear()
                t_pending = None
            y = reading(geom, pose)
            states.append((ev["t"], y.copy(), 0.0))
        elif ev["event"] == "window" and pending:
            apply(t_pending)
            pending.clear()
            t_pending = None

    def state_at(t):
        return [s for s in states if s[0] <= t + 1e-9][-1]

    out = {}
    for m in (e for e in events if e["event"] == "measurement"):
        (b0, b1), (a0, a1) = m["before"], m["after"]
        _, yb, allow_b = state_at(b0)
        _, ya, allow_a = state_at(a0)
        step = max(abs(v) for v in m["move_deg"].values()) * DEG
        ring = (allow_a + min(tsim.overshoot * step, tsim.max_overshoot)) * np.abs(geom.f_n).max()
        diff = gain @ (ya - yb)
        diff = diff + imu.bias_tc * imu.temp_drift * ((a0 + a1) / 2 - (b0 + b1) / 2)
        n_b, n_a = (b1 - b0) * imu.rate + 1, (a1 - a0) * imu.rate + 1
        white = sample_sigma * math.sqrt(1.0 / n_b + 1.0 / n_a)
        drift = gm_drift_sigma(imu.drift_sigma, imu.drift_tau, (b0, b1), (a0, a1)) if imu.drift_model == "gauss-markov" else 0.0
        out[m["id"]] = {"diff": diff, "play": ya - yb, "sigma": math.hypot(white, drift), "allow": ring,
                        "increment": increment(geom, np.array([m["pose_deg"][f] for f in FRAMES]) * DEG,
                                               np.array([m["move_deg"][f] for f in FRAMES]) * DEG)}
    return out


# -- what every run folder must hold --------------------------------------------------------------

# docs/run-folder.md, journal.jsonl: the fields each event must carry (besides t, wall, event)
EVENT_FIELDS = {
    "run_start": {"procedure", "procedure_file", "procedure_sha256", "station", "station_file", "seed", "realtime",
                  "tiltlab_version", "drivers", "operator", "resumed_from"},
    "state": {"from", "to", "reason"},
    "step_start": {"step", "line", "text", "pose_deg"},
    "step_end": {"step", "pose_deg"},
    "command": {"step", "command", "args"},
    "window": {"step", "measurement", "repeat", "phase", "t0", "t1"},
    "measurement": {"id", "step", "line", "label", "repeat", "axes", "pose_deg", "move_deg", "expected_g", "before", "after"},
    "fault": {"step", "reason", "source"},
    "safe_state": {"actions", "ok"},
    "run_end": {"status", "reason", "samples", "last_completed_step"},
}
RUN_FILES = ("procedure.yaml", "station.yaml", "journal.jsonl", "samples.rec", "result.json", "report.md", "report.html")


def assert_run_folder(run_dir: Path, procedure: Path) -> dict:
    for name in RUN_FILES:
        assert (run_dir / name).is_file(), name
    assert (run_dir / "procedure.yaml").read_bytes() == procedure.read_bytes()
    assert (run_dir / "station.yaml").read_bytes() == STATION.read_bytes()
    ev = journal(run_dir)
    assert ev[0]["event"] == "run_start" and ev[-1]["event"] == "run_end"
    assert ev[-1]["status"] == "completed"
    for e in ev:
        assert {"t", "wall", "event"} <= set(e)
        missing = EVENT_FIELDS.get(e["event"], set()) - set(e)
        assert not missing, f"{e['event']} lacks {sorted(missing)}"
    assert [e["t"] for e in ev] == sorted(e["t"] for e in ev)
    rows = np.fromfile(run_dir / "samples.rec", dtype=SAMPLE_DTYPE, offset=128)  # as docs/run-folder.md says
    assert (run_dir / "samples.rec").read_bytes().startswith(b"TILTLAB SAMPLES v1\n")
    assert ev[-1]["samples"] == len(rows)
    assert np.array_equal(rows["seq"], np.arange(len(rows)))  # one segment, no gaps
    result = json.loads((run_dir / "result.json").read_text())
    assert result["status"] == "completed"
    return result


def assert_matches_model(result: dict, pred: dict[int, dict]) -> None:
    assert [m["id"] for m in result["measurements"]] == sorted(pred)
    for m in result["measurements"]:
        p = pred[m["id"]]
        for i, a in enumerate(AXES):
            # the expected increment is the model's, at the commanded pose; pose_deg/move_deg are
            # written to 1e-9 deg, i.e. a 2-arcsec move to 9e-7 of itself
            assert m["expected_g"][a] == pytest.approx(p["increment"][i], rel=2e-6, abs=1e-15)
            assert m["difference_g"][a] == pytest.approx(m["after_g"][a] - m["before_g"][a], rel=1e-9, abs=1e-15)
            err = m["difference_g"][a] - p["diff"][i]
            assert abs(err) <= K * p["sigma"] + p["allow"], (
                f"measurement {m['id']} (step {m['step']}, repeat {m['repeat']}) axis {a}: observed "
                f"{m['difference_g'][a]:+.4e} g, dead-band model {p['diff'][i]:+.4e} g, expected increment "
                f"{m['expected_g'][a]:+.4e} g, {err / p['sigma']:+.1f} sigma (allowance {p['allow']:.1e} g)")
        assert set(m["verdict"]) == set(m["axes"]) == set(m["resolved"])


def assert_report_regenerates(run_dir: Path) -> None:
    before = json.loads((run_dir / "result.json").read_text())
    r = cli("report", str(run_dir), "--format", "json", "--no-plots")
    assert r.exit_code == 0, r.output
    after = json.loads((run_dir / "result.json").read_text())
    assert json.loads(r.stdout) == after
    # only the time the report was made may differ
    for d in (before, after):
        d["header"].pop("report_generated")
    assert after == before


# -- the tests ------------------------------------------------------------------------------------

def test_the_8_step_process_check_run_report(tmp_path):
    proc = PROCEDURES / "paper-triaxial-8step.yaml"
    chk = cli("check", str(proc), "--format", "json")
    assert chk.exit_code == 0, chk.output
    plan = json.loads(chk.stdout)
    assert plan["ok"] and [m["step"] for m in plan["measurements"]] == [5, 7]
    assert {d["code"] for d in plan["diagnostics"]} == {"W451"}  # steps 5 and 7: second-order increments

    run_dir = run_procedure(tmp_path, "paper-triaxial-8step.yaml")
    result = assert_run_folder(run_dir, proc)
    ms = result["measurements"]
    assert [(m["step"], m["axes"]) for m in ms] == [(5, ["x", "y"]), (7, ["z"])]
    # check and run agree on every exact increment
    for m, c in zip(ms, plan["measurements"]):
        for a in AXES:
            assert m["expected_g"][a] == pytest.approx(c["increments_g"][a], rel=1e-9, abs=1e-15)
    # the measured axes get ~1e-10 g: nothing to resolve, and the report says so rather than guessing
    assert [m["verdict"] for m in ms] == [{"x": "degenerate", "y": "degenerate"}, {"z": "degenerate"}]
    assert result["resolution_g"] == {"x": None, "y": None, "z": None}

    pred = predict(run_dir)
    assert_matches_model(result, pred)
    # The dead band shows on the axes the paper does not measure: after the 90° slews the 9.70 µg
    # increment of z (step 5) and of y (step 7) comes out as 9.70 − r/2 = 4.70 µg, not 9.70 µg.
    r = 10e-6
    for m, a in ((ms[0], "z"), (ms[1], "y")):
        e = m["expected_g"][a]
        assert abs(e) == pytest.approx(9.696e-6, rel=1e-3)
        assert abs(m["difference_g"][a] - math.copysign(abs(e) - r / 2, e)) < K * pred[m["id"]]["sigma"]
        assert abs(m["difference_g"][a] - e) > 10 * pred[m["id"]]["sigma"]

    assert_report_regenerates(run_dir)


@pytest.mark.parametrize("name, axes", [("paper-xy-resolution.yaml", ["x", "y"]), ("paper-z-resolution.yaml", ["z"])])
def test_the_paper_resolution_procedures_check_run_report(tmp_path, request, name, axes):
    proc = PROCEDURES / name
    chk = cli("check", str(proc), "--format", "json")
    assert chk.exit_code == 0, chk.output
    plan = json.loads(chk.stdout)

    run_dir = request.getfixturevalue("xy_run") if name.startswith("paper-xy") else run_procedure(tmp_path, name)
    result = assert_run_folder(run_dir, proc)
    ms = result["measurements"]
    assert len(ms) == 9 and [m["repeat"] for m in ms] == [1, 2, 3] * 3
    assert all(m["axes"] == axes for m in ms)
    assert [m["label"] for m in ms[::3]] == [g["label"] for g in result["groups"]]
    # check plans every repeat; the runtime measures at the same commanded poses
    assert [(c["step"], c["repeat"]) for c in plan["measurements"]] == [(m["step"], m["repeat"]) for m in ms]
    for c, m in zip(plan["measurements"], ms):
        for a in AXES:
            assert m["expected_g"][a] == pytest.approx(c["increments_g"][a], rel=1e-9, abs=1e-15)

    pred = predict(run_dir)
    assert_matches_model(result, pred)
    # A few ng per step against a 10 µg dead band and 0.26 µg of noise: the play swallows every step,
    # and no verdict may claim otherwise.
    for m in ms:
        for a in axes:
            assert abs(m["expected_g"][a]) < 2e-8
            assert pred[m["id"]]["play"][AXES.index(a)] == 0.0
            assert m["verdict"][a] in ("below-noise", "degenerate") and m["resolved"][a] is False
    assert result["resolution_g"] == {a: None for a in axes}

    assert_report_regenerates(run_dir)


def test_an_unmeasured_axis_shows_the_hysteresis_of_repeats_without_a_slew(xy_run):
    """xy procedure, first pose: z gets ~9.7 µg per step. Repeat 1 follows a slew (re-centred play):
    Δ − r/2; repeats 2 and 3 step on from the band's edge: the full Δ."""
    ms = json.loads((xy_run / "result.json").read_text())["measurements"][:3]
    pred = predict(xy_run)
    r = 10e-6
    e = [m["expected_g"]["z"] for m in ms]
    assert all(r / 2 < abs(v) < r for v in e)
    model = [math.copysign(abs(e[0]) - r / 2, e[0]), e[1], e[2]]
    for m, want in zip(ms, model):
        s = pred[m["id"]]["sigma"]
        assert pred[m["id"]]["diff"][2] == pytest.approx(want, rel=1e-3)  # scale factor, misalignment, bias_tc
        assert abs(m["difference_g"]["z"] - want) < K * s


def test_a_tripped_interlock_faults_the_run_and_the_report_says_why(tmp_path):
    """A user's procedure whose interlock (y must point down) trips on the way back from 90°."""
    proc = tmp_path / "trip.yaml"
    proc.write_text(f"""tiltlab: 1
procedure: trip
station: {STATION}
params: {{step: 2 arcsec, bound: 30 ug, dwell: 5 s, settle: 1 s}}
interlocks: ["not table.fault", "imu.y < -0.5 g"]
steps:
  - move outer to 0 deg, inner to 0 deg
  - move middle to 90 deg
  - start imu
  - measure: step middle by $step
    axes: [z]
  - move middle to 0 deg
  - home
""", encoding="utf-8")
    assert cli("check", str(proc)).exit_code == 0
    out = tmp_path / "runs"
    r = cli("run", str(proc), "--out", str(out))
    assert r.exit_code == 1
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]  # not the history's tiltlab.sqlite
    ev = journal(run_dir)
    fault = next(e for e in ev if e["event"] == "fault")
    assert fault["source"] == "interlock" and fault["step"] == 5 and "imu.y < -0.5 g" in fault["reason"]
    # y = -sin(middle) in this convention: the trip comes as middle passes 30°, and the safe state
    # brakes the frame (20 deg/s, 20 deg/s²: 10° more) and holds it there
    safe = next(e for e in ev if e["event"] == "safe_state")
    assert safe["ok"] and not safe["table"]["moving"]
    assert 15.0 < safe["table"]["positions_deg"]["middle"] < 30.0
    assert ev[-1]["event"] == "run_end" and ev[-1]["status"] == "faulted" and ev[-1]["last_completed_step"] == 4
    result = json.loads((run_dir / "result.json").read_text())
    assert result["status"] == "faulted" and "imu.y < -0.5 g" in result["reason"]
    assert [f["source"] for f in result["faults"]] == ["interlock"]
    assert len(result["measurements"]) == 1 and any("did not complete" in ln.lower() for ln in result["summary"])
    assert_report_regenerates(run_dir)
