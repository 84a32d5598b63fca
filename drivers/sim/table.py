"""A simulated three-axis turntable: trapezoidal motion, settling, encoder quantisation, limits, faults.

Each frame follows a piecewise-analytic trajectory: a trapezoidal (or triangular) velocity profile
limited by the frame's `max_rate` and `max_accel`, planned from the frame's actual position and
velocity whenever a command arrives, so a command in mid-motion blends in without a jump. After the
profile ends the servo rings: a decaying oscillation `A·exp(-t/τ)·sin(ωt)·(1 − exp(-ωt))`, ω = 2πf,
that overshoots in the direction of travel, with A a fraction of the move (capped); the last factor
makes it start with zero velocity, so position and rate stay continuous at arrival. Oscillations of successive moves
superpose, as they would on a linear servo loop. A frame is in position once the oscillation's
envelope is inside the tolerance window and has stayed there for the dwell.

Nothing is integrated step by step: positions and rates are evaluated in closed form at any time, so
a status() call costs microseconds and a 20-minute virtual run costs no more than a 20-second one.
The simulator evaluates itself lazily at `clock.now()` on each call; the IMU simulator asks for the
true pose at arrays of past and (speculatively) future sample times and is told through a listener
whenever a command changes the trajectory after some time.

Settings (station file, `table:`): the frames' travel, max_rate, max_accel and resolution (the
encoder quantum); the simulator's own keys live in `table.sim:` (see docs/stations.md, "Simulated
drivers"). Angles are radians, times seconds.
"""

from __future__ import annotations

import copy
import math
from bisect import bisect_right
from dataclasses import replace
from typing import Callable

import numpy as np

from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.sim.settings import TableSimParams
from tiltlab.engine.core.devices import DriverFault, TableStatus
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.model.station import Station

# An oscillation whose envelope is below this is cut to exactly zero, so that a table at rest has
# a bit-for-bit constant pose (the IMU simulator's dead band relies on it to skip idle samples).
OSC_CUTOFF = 1e-14  # rad

_DEG = math.pi / 180.0


class _Frame:
    """One gimbal's trajectory history: constant-acceleration segments plus ringing terms."""

    def __init__(self, gimbal, params: TableSimParams, t0: float):
        self.g = gimbal
        self.tau = params.settle_tau
        self.omega = 2.0 * math.pi * params.settle_freq
        # Segment k holds from seg_t[k] to seg_t[k+1]: p(t) = p + v·dt + a·dt²/2.
        self.seg_t: list[float] = [t0]
        self.seg_p: list[float] = [0.0]
        self.seg_v: list[float] = [0.0]
        self.seg_a: list[float] = [0.0]
        # Ringing terms (arrival time, signed amplitude, time after which the term is cut to zero).
        self.osc_t: list[float] = []
        self.osc_a: list[float] = []
        self.osc_end: list[float] = []
        self.live_from = 0  # terms before this index have all ended (by the latest query or command)
        self.quiet_after = t0  # no ringing term is non-zero after this time
        # Moves (start, release): release = when the move is in position and has stopped ringing, or
        # when the next move started, whichever came first; the IMU's stiction latch ends there.
        self.mv_t: list[float] = [t0]
        self.mv_release: list[float] = [t0]
        self.target = 0.0
        self.t_arrive = t0
        self.t_inpos = t0
        # Step repeatability (table.sim.errors): the offset of the true angle drawn at each command
        # from that command's time on (rad).
        self.rep_t: list[float] = []
        self.rep_e: list[float] = []
        self._arrays = None

    def repeat_offset(self, t: np.ndarray) -> np.ndarray:
        """The step repeatability's offset of the true angle at the sorted times t (0 before any draw)."""
        if not self.rep_t:
            return np.zeros(t.shape)
        k = np.searchsorted(np.asarray(self.rep_t), t, side="right") - 1
        return np.where(k >= 0, np.asarray(self.rep_e)[np.maximum(k, 0)], 0.0)

    # -- evaluation ---------------------------------------------------------------------------

    def eval(self, t: float) -> tuple[float, float]:
        """Position (rad) and rate (rad/s) at time t."""
        k = bisect_right(self.seg_t, t) - 1
        if k < 0:
            k = 0
        dt = t - self.seg_t[k]
        if dt < 0.0:
            dt = 0.0
        a = self.seg_a[k]
        v0 = self.seg_v[k]
        p = self.seg_p[k] + v0 * dt + 0.5 * a * dt * dt
        v = v0 + a * dt
        n = len(self.osc_t)
        if self.live_from < n:
            self._retire(t)
            for i in range(self.live_from, n):
                ta = self.osc_t[i]
                if ta < t < self.osc_end[i]:
                    w = self.omega
                    d = t - ta
                    env = self.osc_a[i] * math.exp(-d / self.tau)
                    s, c, q = math.sin(w * d), math.cos(w * d), math.exp(-w * d)
                    p += env * s * (1.0 - q)
                    v += env * ((w * c - s / self.tau) * (1.0 - q) + s * w * q)
        return p, v

    def _retire(self, t: float) -> None:
        """Move live_from past the leading terms that have ended by t (times only go forward here:
        the clock's now at a status query or a command)."""
        n, end = len(self.osc_t), self.osc_end
        while self.live_from < n and end[self.live_from] <= t:
            self.live_from += 1

    def present(self, t: float) -> "_Frame":
        """A copy holding what planning and evaluation at t or later read: the segment before the one
        under way at t (planning cuts at its command's time), what follows, the terms still ringing
        and the last move. Earlier history stays with this frame."""
        self._retire(t)
        c = copy.copy(self)
        k = max(bisect_right(self.seg_t, t) - 2, 0)
        c.seg_t, c.seg_p, c.seg_v, c.seg_a = (x[k:] for x in (self.seg_t, self.seg_p, self.seg_v, self.seg_a))
        j = self.live_from
        c.osc_t, c.osc_a, c.osc_end = (x[j:] for x in (self.osc_t, self.osc_a, self.osc_end))
        c.live_from = 0
        c.mv_t, c.mv_release = self.mv_t[-1:], self.mv_release[-1:]
        c.rep_t, c.rep_e = self.rep_t[-1:], self.rep_e[-1:]
        c._arrays = None
        return c

    def _np(self):
        if self._arrays is None:
            self._arrays = tuple(np.asarray(x, dtype=float) for x in (
                self.seg_t, self.seg_p, self.seg_v, self.seg_a, self.osc_t, self.osc_a, self.osc_end,
                self.mv_t, self.mv_release))
        return self._arrays

    def eval_many(self, t: np.ndarray, want_rate: bool = False):
        if t.size and t[0] >= self.seg_t[-1] and t[0] >= self.quiet_after:
            # At rest on the final segment with no ringing left: the common case, made cheap.
            return np.full(t.shape, self.seg_p[-1]), (np.zeros(t.shape) if want_rate else None)
        seg_t, seg_p, seg_v, seg_a, osc_t, osc_a, osc_end, _, _ = self._np()
        k = np.searchsorted(seg_t, t, side="right") - 1
        np.clip(k, 0, None, out=k)
        dt = np.maximum(t - seg_t[k], 0.0)
        a, v0 = seg_a[k], seg_v[k]
        p = seg_p[k] + v0 * dt + 0.5 * a * dt * dt
        v = v0 + a * dt if want_rate else None
        if osc_t.size and t.size:
            live = (osc_end > t[0]) & (osc_t < t[-1])
            if live.any():
                ta, amp, te = osc_t[live], osc_a[live], osc_end[live]
                d = t[:, None] - ta[None, :]
                on = (d > 0.0) & (t[:, None] < te[None, :])
                d = np.where(on, d, 0.0)
                w = self.omega
                env = np.where(on, amp[None, :] * np.exp(-d / self.tau), 0.0)
                s = np.sin(w * d)
                q = np.exp(-w * d)
                p = p + (env * s * (1.0 - q)).sum(axis=1)
                if want_rate:
                    v = v + (env * ((w * np.cos(w * d) - s / self.tau) * (1.0 - q) + s * w * q)).sum(axis=1)
        return p, v

    def release_many(self, t: np.ndarray) -> np.ndarray:
        if t.size and t[0] >= self.mv_t[-1]:
            return np.full(t.shape, self.mv_release[-1])
        *_, mv_t, mv_release = self._np()
        k = np.clip(np.searchsorted(mv_t, t, side="right") - 1, 0, None)
        return mv_release[k]

    # -- planning -----------------------------------------------------------------------------

    def envelope(self, t: float) -> float:
        """Bound on the ringing amplitude at time t (sum of the live terms' envelopes)."""
        total = 0.0
        for i in range(self.live_from, len(self.osc_t)):
            if self.osc_t[i] <= t < self.osc_end[i]:
                total += abs(self.osc_a[i]) * math.exp(-(t - self.osc_t[i]) / self.tau)
        return total

    def plan(self, t0: float, target: float, vmax: float, amax: float, overshoot: float,
             max_overshoot: float, tolerance: float, dwell: float) -> None:
        """Replace the trajectory after t0 by a profile from the present state to `target`."""
        k = bisect_right(self.seg_t, t0) - 1
        kk = max(k, 0)
        dt = max(t0 - self.seg_t[kk], 0.0)
        p0 = self.seg_p[kk] + self.seg_v[kk] * dt + 0.5 * self.seg_a[kk] * dt * dt
        v0 = self.seg_v[kk] + self.seg_a[kk] * dt
        # Keep history up to t0; a segment that started exactly at t0 is replaced.
        cut = bisect_right(self.seg_t, t0)
        if cut > 1 and self.seg_t[cut - 1] == t0:
            cut -= 1
        del self.seg_t[cut:], self.seg_p[cut:], self.seg_v[cut:], self.seg_a[cut:]
        # A ringing term that had not started yet belongs to an arrival that will not happen.
        keep = bisect_right(self.osc_t, t0)
        del self.osc_t[keep:], self.osc_a[keep:], self.osc_end[keep:]
        self.live_from = min(self.live_from, len(self.osc_t))
        # A dry run commands moves without polling between them: without this the planning below
        # would walk every term since the start of the file, the run's scan loop having no part in it.
        self._retire(t0)
        if self.mv_release[-1] > t0:
            self.mv_release[-1] = t0

        segs, t_arr = trapezoid(t0, p0, v0, target, vmax, amax)
        for (ts, ps, vs, as_) in segs:
            self.seg_t.append(ts)
            self.seg_p.append(ps)
            self.seg_v.append(vs)
            self.seg_a.append(as_)
        amp = math.copysign(min(overshoot * abs(target - p0), max_overshoot), target - p0)
        residual = self.envelope(t_arr)
        if amp != 0.0:
            self.osc_t.append(t_arr)
            self.osc_a.append(amp)
            self.osc_end.append(t_arr + self.tau * math.log(abs(amp) / OSC_CUTOFF) if abs(amp) > OSC_CUTOFF else t_arr)
        total = abs(amp) + residual
        t_tol = t_arr + (self.tau * math.log(total / tolerance) if total > tolerance else 0.0)
        self.target = target
        self.t_arrive = t_arr
        self.t_inpos = t_tol + dwell
        # The move lets go of the IMU's stiction once it is in position and its ringing has died out
        # (cut to zero), so that the play is left centred on the final input, not on a ringing one.
        quiet = max((self.osc_end[i] for i in range(self.live_from, len(self.osc_t))), default=t_arr)
        self.quiet_after = quiet
        self.mv_t.append(t0)
        self.mv_release.append(max(self.t_inpos, quiet))
        self._arrays = None


def _position_error(station: Station, seed: int, harmonics: int = 4):
    """Per frame, an angle-dependent error e(θ) = Σ a_h sin(hθ + φ_h) with Σ|a_h| = accuracy.

    Encoder eccentricity and graduation errors are periodic in the angle; their low harmonics
    dominate. Amplitudes and phases are drawn from the seed, so a station's "unit" is reproducible.
    Returns (amplitudes, phases, orders), each (3, harmonics).
    """
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, 0x7AB1E])))
    w = rng.uniform(0.0, 1.0, (3, harmonics))
    w /= w.sum(axis=1, keepdims=True)
    amp = w * np.array([g.accuracy for g in station.gimbals])[:, None]
    phase = rng.uniform(0.0, 2.0 * math.pi, (3, harmonics))
    return amp, phase, np.tile(np.arange(1.0, harmonics + 1), (3, 1))


def _angle_error(errors) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """`table.sim.errors.angle_error` as (amplitudes, phases, orders), (3, H): S sin hθ + C cos hθ
    = a sin(hθ + φ) with a = √(S² + C²), φ = atan2(C, S); None without any."""
    n = max(len(hs) for hs in errors.angle_error)
    if not n:
        return None
    amp, phase, order = np.zeros((3, n)), np.zeros((3, n)), np.ones((3, n))
    for k, hs in enumerate(errors.angle_error):
        for j, h in enumerate(hs):
            amp[k, j], phase[k, j], order[k, j] = math.hypot(h.sin_rad, h.cos_rad), math.atan2(h.cos_rad, h.sin_rad), h.order
    return amp, phase, order


def _joined(a, b):
    if a is None or b is None:
        return a if b is None else b
    return tuple(np.concatenate((x, y), axis=1) for x, y in zip(a, b))


def trapezoid(t0: float, p0: float, v0: float, target: float, vmax: float, amax: float):
    """Time-optimal rest-to-rest-style profile from (p0, v0) to `target` at rest.

    Returns the constant-acceleration segments [(t_start, p, v, a)], the last one the rest segment at
    the target, and the arrival time. The velocity never exceeds vmax (an initial velocity above it is
    first brought down at amax) and the acceleration is ±amax or 0.
    """
    d = target - p0
    stop = v0 * abs(v0) / (2.0 * amax)
    if v0 == 0.0 and d == 0.0:
        return [(t0, target, 0.0, 0.0)], t0
    if abs(d - stop) <= 1e-15 * max(1.0, abs(target)):
        # Braking alone lands on the target (a stop command, or a move to the stopping point).
        t1 = t0 + abs(v0) / amax
        return [(t0, p0, v0, -math.copysign(amax, v0)), (t1, target, 0.0, 0.0)], t1
    s = 1.0 if d > stop else -1.0
    dist, w0 = s * d, s * v0
    if w0 > vmax:
        vp = vmax
        t_a, x_a, acc = (w0 - vp) / amax, (w0 * w0 - vp * vp) / (2.0 * amax), -amax
    else:
        vp = math.sqrt(amax * dist + 0.5 * w0 * w0)
        if vp > vmax:
            vp = vmax
        t_a, x_a, acc = (vp - w0) / amax, (vp * vp - w0 * w0) / (2.0 * amax), amax
    x_d = vp * vp / (2.0 * amax)
    x_c = max(dist - x_a - x_d, 0.0)
    t_c = x_c / vp if vp > 0 else 0.0
    t_d = vp / amax
    segs = []
    t = t0
    if t_a > 0:
        segs.append((t, p0, v0, s * acc))
        t += t_a
    if t_c > 0:
        segs.append((t, p0 + s * x_a, s * vp, 0.0))
        t += t_c
    segs.append((t, p0 + s * (x_a + x_c), s * vp, -s * amax))
    t += t_d
    segs.append((t, target, 0.0, 0.0))
    return segs, t


ROTATE_FAR = 1.0e6  # rad: where a continuous frame in rate mode is headed (some 4.4 years at 20 deg/s)


class SimTurntable:
    """engine.core.devices.Turntable on simulated physics (see the module docstring).

    Commands are refused by raising the fault bit (never by an exception), as a motion controller
    would: a target beyond travel, a rate above the frame's limit, a move while disabled. A fault
    brakes every frame to rest; `clear_fault()` clears it. Given the same commands at the same times
    the physics is identical bit for bit; its only random part, the optional positioning error
    (`table.sim.position_error`), is drawn from `seed`.
    """

    name = "sim"
    version = "1"

    def __init__(self, station: Station, clock, seed: int = 0):
        self.station = station
        self.clock = clock
        self.seed = seed
        self.params = TableSimParams.from_station(station)
        t0 = clock.now()
        self._frames = [_Frame(g, self.params, t0) for g in station.gimbals]
        self._index = {f: i for i, f in enumerate(FRAMES)}
        self._enabled = False
        self._fault = False
        self._fault_reason = ""
        self._closed = False
        self._listeners: list[Callable[[float], None]] = []
        self.commands = 0  # trajectory changes so far (for tests and emulators)
        err = _joined(_position_error(station, seed) if self.params.position_error else None,
                      _angle_error(self.params.errors))
        # (amplitudes, phases) of the true angle's error terms and their orders h: each (3, H)
        self._err, self._err_h = (None, None) if err is None else (err[:2], err[2])
        # the step repeatability's draws (table.sim.errors), one per command, in command order
        self._rep_sigma = self.params.errors.step_repeatability_rad
        self._rep_rng = (np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, 0x5EED])))
                         if any(self._rep_sigma) else None)
        self._rev = 0  # bumped by every change of state; keys the status cache
        self._cache = None

    # -- protocol -----------------------------------------------------------------------------

    def connect(self) -> None:
        self._check_open()

    def enable(self) -> None:
        self._check_open()
        self._enabled = True
        self._rev += 1

    def move_to(self, frame: str, angle: float, rate: float | None = None) -> None:
        self._check_open()
        i = self._frame_index(frame)
        self._command(i, float(angle), rate, f"move_to {frame} {angle / _DEG:.6f} deg")

    def move_by(self, frame: str, delta: float, rate: float | None = None) -> None:
        self._check_open()
        i = self._frame_index(frame)
        # Relative to the setpoint, not to the ringing actual position: n steps of Δ land on n·Δ.
        self._command(i, self._frames[i].target + float(delta), rate, f"move_by {frame} {delta / _DEG:.6f} deg")

    def status(self) -> TableStatus:
        now = self.clock.now()
        cache = self._cache
        if cache is not None and cache[0] == self._rev and cache[1] <= now < cache[2]:
            return cache[3]
        positions, in_pos = {}, {}
        moving = False
        still_until = math.inf  # the status cannot change before this unless a command comes
        for name, f in zip(FRAMES, self._frames):
            p, _ = f.eval(now)
            res = f.g.resolution
            positions[name] = round(p / res) * res
            in_pos[name] = now >= f.t_inpos
            if now < f.t_arrive or any(f.osc_end[i] > now for i in range(f.live_from, len(f.osc_t))):
                still_until = now  # moving or ringing: valid for this instant only
            elif f.t_inpos > now:
                still_until = min(still_until, f.t_inpos)
            moving = moving or now < f.t_arrive
        st = TableStatus(positions, in_pos, self._enabled, self._fault, self._fault_reason, moving)
        # A table at rest answers the scan loop's status() from the last one (TableStatus is frozen).
        self._cache = (self._rev, now, still_until, st) if still_until > now else None
        return st

    def horizon(self) -> tuple[float, float] | None:
        """What status() will answer before the next call on this object, for the scan loop's skip
        of quiet scans in virtual time (engine/core/run/executor.py, `Executor._quiet_scans`).

        Returns (t_flags, t_pos) in clock time: until another method of this table is called (a
        command, a stop, an injected fault), status() at any time before t_flags reports the same
        in_position, moving, enabled and fault as now, and at any time before t_pos the same
        positions. The flags change only where a frame arrives (t_arrive) or comes into position
        (t_inpos); positions are constant once a frame has arrived and its ringing is cut to zero.
        None: no promise (a subclass that answers status() its own way, a closed table).
        """
        if self._closed or type(self).status is not SimTurntable.status:
            return None
        now = self.clock.now()
        t_flags = t_pos = math.inf
        for f in self._frames:
            for te in (f.t_arrive, f.t_inpos):
                if te > now and te < t_flags:
                    t_flags = te
            if now < f.t_arrive or any(f.osc_end[i] > now for i in range(f.live_from, len(f.osc_t))):
                t_pos = now
        return t_flags, t_pos

    def stop(self) -> None:
        """Brake every frame to rest at its max_accel; the stopping point becomes the setpoint."""
        self._check_open()
        self._brake_all()

    def hold(self) -> None:
        """Hold position: brake to rest if moving, then keep the servo on the stopping point."""
        self._check_open()
        self._brake_all()

    def disable(self) -> None:
        """Servo off; a moving frame is braked to rest first (a real table drops its brakes)."""
        self._check_open()
        self._brake_all()
        self._enabled = False
        self._rev += 1

    def close(self) -> None:
        if not self._closed:
            self._brake_all()
            self._closed = True

    # -- extras for tests, the IMU simulator and emulators ------------------------------------

    def inject_fault(self, reason: str) -> None:
        """Raise the fault bit as the controller would (e.g. an amplifier fault); brakes to rest."""
        self._raise_fault(reason)

    def clear_fault(self) -> None:
        self._fault = False
        self._fault_reason = ""
        self._rev += 1

    def true_pose(self) -> np.ndarray:
        return self.true_pose_at(np.array([self.clock.now()]))[0]

    def rate(self) -> np.ndarray:
        return self.rate_at(np.array([self.clock.now()]))[0]

    def true_pose_at(self, t) -> np.ndarray:
        """True (unquantised) poses at the sorted times `t`: shape (n, 3), (outer, middle, inner)."""
        return self.motion_at(t)[0]

    def rate_at(self, t) -> np.ndarray:
        """Frame rates (rad/s) at the sorted times `t`: shape (n, 3)."""
        return self.motion_at(t)[1]

    def motion_at(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Poses, rates and release times at the sorted times `t`, each (n, 3), in one pass.

        The release time of a frame at t is when the move under way at t is (or was) in position
        with its ringing died out, or when the next command superseded it: the IMU simulator's
        stiction latch ends there.
        """
        t = np.asarray(t, dtype=float)
        if self._err is None and self._rep_rng is None and t.size and all(t[0] >= f.seg_t[-1] and t[0] >= f.quiet_after and t[0] >= f.mv_t[-1]
                                                for f in self._frames):
            # Every frame at rest on its final segment, no ringing, its last move's release known:
            # the values eval_many and release_many give in that case, without their per-frame arrays.
            shape = (t.shape[0], len(self._frames))
            pose, release = np.empty(shape), np.empty(shape)
            pose[:] = [f.seg_p[-1] for f in self._frames]
            release[:] = [f.mv_release[-1] for f in self._frames]
            return pose, np.zeros(shape), release
        pv = [f.eval_many(t, want_rate=True) for f in self._frames]
        pose = np.stack([x[0] for x in pv], axis=-1)
        rate = np.stack([x[1] for x in pv], axis=-1)
        release = np.stack([f.release_many(t) for f in self._frames], axis=-1)
        if self._err is not None:
            # The servo puts the encoder on the trajectory; the frame's true angle is off by e(θ).
            (amp, phase), h = self._err, self._err_h
            arg = pose[..., None] * h + phase
            rate = rate * (1.0 + (amp * h * np.cos(arg)).sum(axis=-1))
            pose = pose + (amp * np.sin(arg)).sum(axis=-1)
        if self._rep_rng is not None:
            pose = pose + np.stack([f.repeat_offset(t) for f in self._frames], axis=-1)
        return pose, rate, release

    def position_error(self, angles) -> np.ndarray:
        """True minus encoder angle of each frame at encoder angles (..., 3): zero unless simulated."""
        angles = np.asarray(angles, dtype=float)
        if self._err is None:
            return np.zeros_like(angles)
        (amp, phase), h = self._err, self._err_h
        return (amp * np.sin(angles[..., None] * h + phase)).sum(axis=-1)

    @property
    def true_geometry(self):
        """The chain the simulated IMU reads through: the station's ideal chain with this table's true
        tilt and non-orthogonality (`table.sim.errors`; its angle error and step repeatability are in
        the true pose, `motion_at`)."""
        e = self.params.errors
        geom = self.station.ideal_geometry
        return replace(geom, errors=e.geometric_only()) if e.kinematic else geom

    def setpoints(self) -> dict[str, float]:
        return {name: f.target for name, f in zip(FRAMES, self._frames)}

    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def fault(self) -> bool:
        return self._fault

    @property
    def fault_reason(self) -> str:
        return self._fault_reason

    def at_rest(self) -> bool:
        """Every frame has finished its motion profile (the safe-state check of tests).

        The servo may still ring about the setpoint by less than max_overshoot, decaying.
        """
        now = self.clock.now()
        return all(now >= f.t_arrive for f in self._frames)

    def add_listener(self, callback: Callable[[float], None]) -> None:
        """`callback(t)` is called whenever the trajectory changes from time t on."""
        self._listeners.append(callback)

    # -- internals ----------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise DriverFault("sim table: used after close()")

    def _frame_index(self, frame: str) -> int:
        try:
            return self._index[frame]
        except KeyError:
            raise ValueError(f"unknown frame {frame!r}; frames are outer, middle, inner") from None

    def _command(self, i: int, target: float, rate: float | None, what: str) -> None:
        if self._fault:
            return  # a faulted controller ignores motion commands until the fault is cleared
        g = self.station.gimbals[i]
        vmax = g.max_rate if rate is None else float(rate)
        refused = self._refusal(g, target, vmax)
        if refused:
            self._raise_fault(f"{what}: {refused}")
        else:
            if self._rep_rng is not None and self._rep_sigma[i] > 0:
                # where this move will land: the servo's repeatability, from the command on
                f = self._frames[i]
                f.rep_t.append(self.clock.now())
                f.rep_e.append(float(self._rep_rng.normal(0.0, self._rep_sigma[i])))
            self._plan(i, target, vmax)

    def _refusal(self, g, target: float, vmax: float) -> str | None:
        """Why the controller refuses a move of frame `g` to `target` at `vmax` (None: it does not),
        the first reason in the order a controller checks them."""
        if not self._enabled:
            return "the table is disabled (enable it first)"
        if not math.isfinite(target):
            return "target is not a finite angle"
        if not g.within_travel(target):
            return (f"target beyond the {g.name} frame's travel "
                    f"[{g.travel[0] / _DEG:g} deg, {g.travel[1] / _DEG:g} deg]")
        if not vmax > 0:
            return "rate must be positive"
        if not g.rate_allowed(vmax):
            return f"rate {vmax / _DEG:g} deg/s exceeds the {g.name} frame's max_rate {g.max_rate / _DEG:g} deg/s"
        return None

    def _plan(self, i: int, target: float, vmax: float) -> None:
        now = self.clock.now()
        p = self.params
        f = self._frames[i]
        f.plan(now, target, vmax, f.g.max_accel, p.overshoot, p.max_overshoot, p.tolerance, p.dwell)
        self.commands += 1
        self._rev += 1
        for cb in self._listeners:
            cb(now)

    def rotate(self, frame: str, rate: float) -> None:
        """Rate mode: the frame accelerates at its max_accel to `rate` (rad/s, signed) and keeps it
        (a limited frame until the end of its travel); refused like a move (the fault bit) when the
        rate exceeds max_rate or the table is disabled. A zero rate brakes the frame to rest."""
        self._check_open()
        i = self._frame_index(frame)
        rate = float(rate)
        if rate == 0.0:
            self._brake(i)
            return
        g = self.station.gimbals[i]
        now = self.clock.now()
        here, _ = self._frames[i].eval(now)
        if g.travel is not None:
            target = g.travel[1] if rate > 0 else g.travel[0]
        else:  # a target the frame never reaches: it turns at `rate` until told otherwise
            target = here + math.copysign(ROTATE_FAR, rate)
        self._command(i, target, abs(rate) if math.isfinite(rate) else rate,
                      f"rotate {frame} at {rate / _DEG:.6f} deg/s")

    def brake(self, frame: str) -> None:
        """Brake one frame to rest at its max_accel (a controller that stops one axis, as the
        ACUTROL's Mode Off does); the stopping point becomes its setpoint."""
        self._check_open()
        self._brake(self._frame_index(frame))

    def _brake_all(self) -> None:
        for i in range(len(self._frames)):
            self._brake(i)

    def _brake(self, i: int) -> None:
        now = self.clock.now()
        f = self._frames[i]
        if now < f.t_arrive:
            # Brake the planned path; the ringing rides on top and decays by itself.
            k = max(bisect_right(f.seg_t, now) - 1, 0)
            dt = now - f.seg_t[k]
            path_p = f.seg_p[k] + f.seg_v[k] * dt + 0.5 * f.seg_a[k] * dt * dt
            path_v = f.seg_v[k] + f.seg_a[k] * dt
            stop = path_p + path_v * abs(path_v) / (2.0 * f.g.max_accel)
            self._plan(i, stop, f.g.max_rate)

    def _raise_fault(self, reason: str) -> None:
        if not self._fault:
            self._fault = True
            self._fault_reason = reason
            self._rev += 1
        self._brake_all()


class SimMotion:
    """The simulated table's timing of moves, for the checker's duration estimate
    (engine/core/check/checker.py TrapezoidMotion's protocol): the same physics as SimTurntable (trapezoid,
    ringing decay to the tolerance, in-position dwell), driven on a virtual clock of its own."""

    def __init__(self, station: Station, pose=None):
        # a table that starts at `pose` (rad) got there long before t = 0 and is at rest
        self.clock = VirtualClock(-3600.0 if pose is not None else 0.0)
        self.table = SimTurntable(station, self.clock)
        self.table.enable()
        if pose is not None:
            for frame, angle in zip(FRAMES, pose):
                self.table.move_to(frame, float(angle))

    def command(self, t: float, plan) -> float:
        """Commands an interpreter MovePlan at `t`; returns when every frame is in position."""
        self.clock.sleep_until(t)
        for tg in plan.targets:
            frame = FRAMES[tg.frame]
            if tg.relative:
                self.table.move_by(frame, tg.value, plan.rate)
            else:
                self.table.move_to(frame, tg.value, plan.rate)
        return max(f.t_inpos for f in self.table._frames)

    def rotate(self, t: float, k: int, spin) -> None:
        """Rate mode from `t` at the segment's rate (engine/core/check/rate_check.Spin), as the table turns."""
        self.clock.sleep_until(t)
        self.table.rotate(FRAMES[k], spin.v1_rad_s)

    def brake(self, t: float, k: int) -> float:
        """Brakes frame k at `t`; returns when it is in position again."""
        self.clock.sleep_until(t)
        self.table.brake(FRAMES[k])
        return self.table._frames[k].t_inpos

    def rest_angle(self, t: float, k: int) -> float:
        """Frame k's encoder at `t`, where the run reads the angle a rate segment left it at."""
        return self.position(t)[k]

    def position(self, t: float) -> list[float]:
        """The encoders at `t` (not before the last command)."""
        self.clock.sleep_until(t)
        pos = self.table.status().positions
        return [pos[f] for f in FRAMES]

    def copy(self) -> "SimMotion":
        """An independent model from the present on (the checker's fork at an `if`): the frames' history
        before now is left out, so a copy costs the same late in a file as early."""
        c = copy.copy(self)
        c.clock = copy.deepcopy(self.clock)
        t = c.clock.now()
        c.table = copy.copy(self.table)
        c.table.clock = c.clock
        c.table._frames = [f.present(t) for f in self.table._frames]
        c.table._listeners = list(self.table._listeners)
        c.table._cache = None
        return c
