"""A simulated accelerometer triad on the simulated turntable.

Sample k is taken at t = k / rate on the clock's time grid. For each sample, in this order:

1. the true input: `gimbal.reading(table.true_geometry, pose)` at the table's true (unquantised) pose at
   that sample's time, from the station's chain, mounting, output convention and local g, with the
   simulated table's own tilt and non-orthogonality (`table.sim.errors`, never the declared ones);
2. the resolution dead band: per axis a play (backlash) operator of width r = `imu.resolution` on
   the noise-free input; the output stays where it was until the input leaves the band
   [y - r/2, y + r/2], then it is dragged along. While the table turns faster than
   `sim.breakaway_rate` the sensor's stiction is broken and the play is re-centred (y = input); it
   stays broken until the move that broke it is in position (the table's release time), so that after
   a slew the play is centred and a small step Δ changes the output by max(0, |Δ| − r/2): the
   IEEE 1293 50 % criterion then puts the resolution at exactly r (docs/stations.md,
   "Simulated drivers");
3. scale-factor error and misalignment: `diag(1 + s) · (I + M) · y` with M the small-angle
   cross-axis matrix (M[i, j]: sensitivity of axis i to input along j, radians), plus the
   second-order term `K2 ∘ y²` (`sim.k2`, per axis, g/g²): the calibration model of
   engine/model/calibration_fit.py;
4. bias, bias temperature coefficient × (T − T_ref), bias drift (random walk or first-order
   Gauss–Markov), white noise of one-sided density N (per-sample σ = N·√(rate/2));
5. output quantisation to the LSB.

The batch's `gyro`: where the unit has a gyro triad (station `imu.gyro`), its output in rad/s: the
body's inertial rate ω (the table's frame rates through the chain, `body_rate`, plus the earth's rate
at the station's latitude, engine/model/earth.py) in IMU axes, through `imu.sim.gyro`'s errors:
`diag(1 + s)·(I + M)·ω + K2∘ω² + b + G∘f + noise`, f the specific force in g on each axis, the white
noise of angle random walk N per-sample σ = N·√rate (docs/gyro.md). Without a gyro triad it is the
table's rate alone (a perfect gyro, no earth rate), for frame formats that carry one.

Everything the input does not depend on (noise, drift increments) is drawn from a seeded numpy
Generator in fixed blocks indexed by the sample number, so a run is reproducible bit for bit given the
seed, whatever the scan period or read pattern. Samples are computed ahead in vectorised chunks; the
turntable tells the IMU (a listener) when a command changes the trajectory after time t, and samples
after t are recomputed. A read per scan therefore costs a few microseconds: it slices what is already
computed.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from tiltlab.drivers.sim.settings import ImuSimParams
from tiltlab.engine.core.devices import DriverFault, ImuBatch
from tiltlab.engine.lang import units as u
from tiltlab.engine.model.earth import earth_rate_nav
from tiltlab.engine.model.gimbal import Geometry, elementary, output_vector, reading
from tiltlab.engine.model.station import Station

G = u.STANDARD_GRAVITY
SILENCE = 0.5  # s without a sample after which alive() is false
_BLOCK = 4096  # rows of random numbers drawn at a time
_CHUNK = 2.0  # s of samples computed ahead per chunk (a command recomputes from its time on)
_MIN_CHUNK = 256  # samples: at low rates the per-chunk overhead, not the samples, would dominate
_KEEP = 512  # delivered rows kept before trimming (the buffer is copied on every chunk)
_EPS = 1e-9  # slack on the time grid: k/rate vs. a clock that accumulated rounding
# The first word of a unit's spawn key (SimImu's unit_stream): no child that SeedSequence(seed).spawn()
# makes for the single unit's streams has a key that starts with it.
UNIT_STREAMS = 0x0417


def play(x: np.ndarray, reset: np.ndarray, y0: np.ndarray | None, half: float) -> np.ndarray:
    """Play (backlash) operator per column of x (n, 3), half-width `half`, re-centred where `reset`.

    y[k] = x[k] where reset[k], else clamp(y[k-1], x[k] - half, x[k] + half); y[-1] = y0 (None:
    centred on the first input). Runs where the input stays inside the band, or where the play is
    re-centred, are done in numpy; only samples that drag the play go through a Python loop.
    """
    n = x.shape[0]
    if n == 0 or half <= 0.0:
        return x.copy()
    y = np.empty_like(x)
    cur = x[0].copy() if y0 is None else np.array(y0, dtype=float)
    edges = np.flatnonzero(np.diff(reset.view(np.int8))) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [n]))
    for a, b in zip(starts.tolist(), ends.tolist()):
        if reset[a]:
            y[a:b] = x[a:b]
            cur = x[b - 1].copy()
            continue
        seg = x[a:b]
        # Which axes' inputs stay inside the band all along (all of them while the table rests): one
        # vectorised test for the three, the same comparisons as clamp's below.
        inside = ((seg - half) <= cur).all(axis=0) & (cur <= (seg + half)).all(axis=0)
        for j in range(3):
            # Written as clamp(c, v - half, v + half), with the same roundings as the definition.
            c = float(cur[j])
            if inside[j]:
                y[a:b, j] = c
                continue
            col = seg[:, j]
            out = y[a:b, j]
            for i, v in enumerate(col.tolist()):
                lo = v - half
                if c < lo:
                    c = lo
                else:
                    hi = v + half
                    if c > hi:
                        c = hi
                out[i] = c
            cur[j] = c
    return y


def body_rate(geom: Geometry, pose: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Angular rate of the IMU body w.r.t. the navigation frame, in IMU axes (rad/s): (..., 3).

    With C = M·R_i·R_m·R_o (passive), ω = M·(s_i θ̇_i e_i + R_i·(s_m θ̇_m e_m + R_m·s_o θ̇_o e_o)), so
    that dC/dt = −[ω×]·C. The earth's rate is the caller's to add.
    """
    e = np.eye(3)
    ax, sg = geom.axes, geom.signs
    r_i = elementary(ax[2], sg[2] * pose[..., 2])
    r_m = elementary(ax[1], sg[1] * pose[..., 1])
    w = sg[1] * rate[..., 1, None] * e[ax[1]] + (r_m @ (sg[0] * rate[..., 0, None] * e[ax[0]])[..., None])[..., 0]
    w = sg[2] * rate[..., 2, None] * e[ax[2]] + (r_i @ w[..., None])[..., 0]
    return w @ geom.mounting.T



def triad_errors(x: np.ndarray, gain: np.ndarray | None, k2: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """A triad's output for its input x (n, 3): the gain (1 + scale factor) times (I + misalignment),
    the second-order term k2·x², and the bias, as both the accelerometers and the gyros have them."""
    out = x if gain is None else x @ gain.T
    if k2.any():
        out = out + k2 * x * x
    if bias.any():
        out = out + bias
    return out

class _Rows:
    """Standard normals by sample number: rows [base, base + len(z)) of one endless seeded stream,
    drawn in fixed blocks, so row r is the same whatever the chunking."""

    def __init__(self, rng: np.random.Generator, width: int):
        self.rng, self.width = rng, width
        self.z = np.empty((0, width))
        self.base = 0
        self.drawn = 0

    def rows(self, r0: int, r1: int, floor: int) -> np.ndarray:
        """Rows [r0, r1); rows before `floor` (the oldest undelivered sample's) are dropped: they are
        never recomputed."""
        while self.drawn < r1:
            block = self.rng.standard_normal((_BLOCK, self.width))
            lo = min(max(0, floor - self.base), self.z.shape[0])
            self.z = np.concatenate((self.z[lo:], block))
            self.base += lo
            self.drawn += _BLOCK
        i0 = r0 - self.base
        if i0 < 0:
            raise RuntimeError("sim imu: random rows were discarded before use")
        return self.z[i0:i0 + (r1 - r0)]


class _Gyro:
    """The simulated gyro triad's part of a chunk (module docstring)."""

    def __init__(self, station: Station, rng: np.random.Generator, params, rate: float):
        self.p = params
        geom = station.geometry
        # C·Ω_n and C·f_n through reading(): the same closed-form rotation as the accelerometers'
        self._earth = Geometry(geom.axes, geom.signs, geom.mounting, earth_rate_nav(station.latitude))
        self._force = Geometry(geom.axes, geom.signs, geom.mounting, output_vector("specific-force", station.local_g))
        k = np.diag(1.0 + params.scale_factor) @ (np.eye(3) + params.misalignment)
        self._gain = None if np.array_equal(k, np.eye(3)) else k
        self._sigma = params.noise * math.sqrt(rate)
        self._rows = _Rows(rng, 3) if self._sigma > 0 else None

    def output(self, pose: np.ndarray, table_rate: np.ndarray, r0: int, r1: int, floor: int) -> np.ndarray:
        p = self.p
        w = table_rate + reading(self._earth, pose)
        out = triad_errors(w, self._gain, p.k2, p.bias)
        if p.g_sensitivity.any():
            out = out + p.g_sensitivity * reading(self._force, pose)
        if self._rows is not None:
            out = out + self._sigma * self._rows.rows(r0, r1, floor)
        return out


class SimImu:
    """engine.core.devices.Imu on simulated physics (see the module docstring)."""

    name = "sim"
    version = "1"

    def __init__(self, station: Station, table, clock, seed: int = 0, unit_stream: int | None = None):
        """`unit_stream`: the unit's index k on an `imus:` station (None: the station's one `imu:`);
        unit k draws from its own seed stream, (seed, UNIT_STREAMS, k), so that no unit's settings or
        reads change another's samples, and a single unit's stream is (seed) as it always was."""
        self.station = station
        self.table = table
        self.clock = clock
        self.seed = seed
        self.params = p = ImuSimParams.from_station(station)
        # the table's truth (its tilt and non-orthogonality: table.sim.errors), not the declared errors
        self.geometry = getattr(table, "true_geometry", station.ideal_geometry)
        if unit_stream is not None:  # the table was built from the station, whose mounting is its first unit's
            self.geometry = replace(self.geometry, mounting=station.mounting,
                                    f_n=output_vector(station.output, station.local_g))
        self.dt = 1.0 / p.rate
        self._rate = p.rate
        self._sigma = p.density * math.sqrt(p.rate / 2.0)
        self._half = p.resolution / 2.0
        k = np.diag(1.0 + p.scale_factor) @ (np.eye(3) + p.misalignment)
        self._gain = None if np.array_equal(k, np.eye(3)) else k
        self._silence = max(SILENCE, 3.0 * self.dt)
        ss = (np.random.SeedSequence(seed) if unit_stream is None else
              np.random.SeedSequence(seed, spawn_key=(UNIT_STREAMS, unit_stream)))
        # The gyro's stream is a third child: spawn(3)'s first two are spawn(2)'s, so a gyro leaves the
        # accelerometers' numbers as they were.
        noise_seq, init_seq, gyro_seq = ss.spawn(3)
        self._rows = _Rows(np.random.Generator(np.random.PCG64(noise_seq)), 6)
        init = np.random.Generator(np.random.PCG64(init_seq))
        self._gyro_model = (None if p.gyro is None else
                            _Gyro(station, np.random.Generator(np.random.PCG64(gyro_seq)), p.gyro, p.rate))
        self._drift0 = (init.standard_normal(3) * p.drift_sigma if p.drift_model == "gauss-markov"
                        else np.zeros(3))
        self._phi = math.exp(-self.dt / p.drift_tau)
        # Computed samples k in [kb, ke): times, outputs and the state needed to continue from them.
        self._started_once = False
        self._k_origin = 0  # grid index of the first sample ever (random row 0)
        self._kb = self._ke = self._kd = 0
        self._t = np.empty(0)
        self._out = np.empty((0, 3))
        self._temp = np.empty(0)
        self._gyro = np.empty((0, 3))
        self._y = np.empty((0, 3))
        self._drift = np.empty((0, 3))
        self._latch = np.empty(0)
        self._latch_cap = math.inf  # a command at this time ends any stiction latch carried past it
        self._still: tuple[bytes, np.ndarray] | None = None  # (pose, reading) of the table at rest
        # Production: list of [t_on, t_off] intervals; samples outside are lost (stopped, stalled).
        self._on: list[list[float]] = []
        self._running = False
        self._stalled = False
        self._seq = 0
        self._closed = False
        table.add_listener(self._invalidate)

    # -- protocol -----------------------------------------------------------------------------

    def start(self) -> None:
        self._check_open()
        if self._running:
            return
        now = self.clock.now()
        if not self._started_once:
            k0 = math.ceil(now * self.params.rate - _EPS)
            self._started_once = True
            self._k_origin = self._kb = self._ke = self._kd = k0
        self._running = True
        if not self._stalled:
            self._on.append([now, math.inf])

    def read(self) -> ImuBatch:
        if self._closed:
            raise DriverFault("sim imu: used after close()")
        if not self._started_once:
            return ImuBatch.empty()
        rate = self._rate
        kdue = math.floor(self.clock.now() * rate + _EPS) + 1
        kd = self._kd
        if kdue <= kd:
            return ImuBatch.empty()
        if kdue > self._ke:
            self._compute(max(kdue, self._ke + max(_MIN_CHUNK, int(_CHUNK * rate))))
        kb = self._kb
        i0, i1 = kd - kb, kdue - kb
        t = self._t[i0:i1]
        out, temp, gyro = self._out[i0:i1], self._temp[i0:i1], self._gyro[i0:i1]
        self._kd = kdue
        on = self._on
        # Python floats, not numpy scalars: this test runs on every scan.
        if not (len(on) == 1 and on[0][0] <= kd * self.dt + _EPS and (kdue - 1) * self.dt <= on[0][1]):
            keep = self._produced(t)
            t, out, temp, gyro = t[keep], out[keep], temp[keep], gyro[keep]
        if kdue - kb > _KEEP:
            self._trim()
        n = t.shape[0]
        if n == 0:
            return ImuBatch.empty()
        seq = np.arange(self._seq, self._seq + n, dtype=np.int64)
        self._seq += n
        return ImuBatch(seq, t, out, temp, gyro)

    def alive(self) -> bool:
        if self._closed or not self._on:
            return False
        now = self.clock.now()
        t_on, t_off = self._on[-1]
        last = min(now, t_off)
        if last < t_on:
            return False
        # The latest grid time at or before `last` that is not before t_on: when a sample was produced.
        k = math.floor(last * self.params.rate + _EPS)
        t_last = k * self.dt
        if t_last < t_on - _EPS:
            return now - t_on < self._silence and t_off == math.inf
        return now - t_last < self._silence

    def horizon(self) -> float | None:
        """What read() and alive() will do before the next call on this object, for the scan loop's
        skip of quiet scans in virtual time (engine/core/run/executor.py, `Executor._quiet_scans`).

        Returns math.inf while the IMU is running, producing and alive: until another method of
        this IMU is called (stop, stall, close), alive() stays true, every read() returns exactly
        the grid samples due by the clock (none from the future) and no counters. None: no promise
        (stopped, stalled, just started, or a subclass that reads its own way).
        """
        cls = type(self)
        if cls.read is not SimImu.read or cls.alive is not SimImu.alive or self._closed:
            return None
        if not (self._running and not self._stalled and self._on and self._on[-1][1] == math.inf):
            return None
        # alive() is true from the start on: `now - t_on < silence` until the first sample, then
        # `now - t_last < dt` with dt < silence.
        return math.inf if self.alive() else None

    def peek(self, nows: list[float]):
        """What read() called at each of the clock times `nows` in turn (increasing, none before now)
        would deliver, without delivering it: (accel, temp, due), `due[j]` the number of those samples
        delivered by the j-th call. For the scan loop's skip of quiet scans under an interlock on
        samples (engine/core/run/executor.py); computes ahead exactly as read() would. None where horizon()
        makes no promise or samples of an earlier on-interval may still be due."""
        if not nows or self.horizon() is None:
            return None
        rate, kd = self._rate, self._kd
        due = [max(math.floor(t * rate + _EPS) + 1, kd) - kd for t in nows]
        n = due[-1]
        on = self._on
        if not (len(on) == 1 and on[0][0] <= kd * self.dt + _EPS):
            return None
        if kd + n > self._ke:
            self._compute(max(kd + n, self._ke + max(_MIN_CHUNK, int(_CHUNK * rate))))
        i0 = kd - self._kb
        return self._out[i0:i0 + n], self._temp[i0:i0 + n], due

    def stop(self) -> None:
        self._check_open()
        if self._running:
            self._running = False
            if not self._stalled and self._on:
                self._on[-1][1] = self.clock.now()

    def close(self) -> None:
        if not self._closed:
            self.stop()
            self._closed = True

    # -- extras for tests and emulators -------------------------------------------------------

    def stall(self, on: bool = True) -> None:
        """Simulate a device that stops sending (on=True) or resumes (on=False); seq stays gapless."""
        now = self.clock.now()
        if on and not self._stalled:
            self._stalled = True
            if self._running and self._on and self._on[-1][1] == math.inf:
                self._on[-1][1] = now
        elif not on and self._stalled:
            self._stalled = False
            if self._running:
                self._on.append([now, math.inf])

    @property
    def samples_produced(self) -> int:
        return self._seq

    # -- internals ----------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise DriverFault("sim imu: used after close()")

    def _produced(self, t: np.ndarray) -> np.ndarray:
        keep = np.zeros(t.shape[0], dtype=bool)
        for t_on, t_off in self._on:
            keep |= (t >= t_on - _EPS) & (t <= t_off + _EPS)
        # Intervals that ended before these samples will never matter again.
        while len(self._on) > 1 and self._on[0][1] < t[-1]:
            self._on.pop(0)
        return keep

    def _invalidate(self, tc: float) -> None:
        """The table's trajectory changed from tc on: samples after tc are no longer right."""
        if not self._started_once:
            return
        k_keep = math.floor(tc * self.params.rate + _EPS) + 1
        k_keep = max(k_keep, self._kd, self._kb)
        if k_keep < self._ke:
            n = k_keep - self._kb
            self._t, self._out, self._temp, self._gyro = self._t[:n], self._out[:n], self._temp[:n], self._gyro[:n]
            self._y, self._drift, self._latch = self._y[:n], self._drift[:n], self._latch[:n]
            self._ke = k_keep
        self._latch_cap = min(self._latch_cap, tc)

    def _trim(self) -> None:
        # Keep the last delivered row: its state continues the next chunk.
        n = self._kd - 1 - self._kb
        if n <= 0:
            return
        self._t, self._out, self._temp, self._gyro = self._t[n:], self._out[n:], self._temp[n:], self._gyro[n:]
        self._y, self._drift, self._latch = self._y[n:], self._drift[n:], self._latch[n:]
        self._kb += n

    def _normals(self, r0: int, r1: int) -> np.ndarray:
        """Standard normals of random rows [r0, r1) (row = sample number since the first start)."""
        return self._rows.rows(r0, r1, self._kd - self._k_origin)

    def _compute(self, k1: int) -> None:
        p = self.params
        k0 = self._ke
        n = k1 - k0
        k = np.arange(k0, k1)
        t = k * self.dt
        pose, rate, release = self.table.motion_at(t)
        still = not rate.any() and bool((pose == pose[0]).all())
        if still:  # the table at rest: one reading for the whole chunk (the last pose's, kept)
            key = pose[0].tobytes()
            if self._still is None or self._still[0] != key:
                self._still = (key, reading(self.geometry, pose[:1]))
            x = np.repeat(self._still[1], n, axis=0)
            gyro = np.zeros((n, 3))
        else:
            x = reading(self.geometry, pose)
            gyro = body_rate(self.geometry, pose, rate)
        if self._gyro_model is not None:
            gyro = self._gyro_model.output(pose, gyro, k0 - self._k_origin, k1 - self._k_origin,
                                           self._kd - self._k_origin)

        # Stiction latch: broken from a sample where a frame turns faster than breakaway_rate until
        # that move's release time; a later command (latch_cap) ends it.
        fast = np.abs(rate) > p.breakaway_rate
        rel = np.where(fast, release, -math.inf).max(axis=1)
        if self._ke > self._kb:
            carry_latch = float(self._latch[-1])
            carry_y = self._y[-1]
            carry_drift = self._drift[-1]
        else:
            carry_latch, carry_y, carry_drift = -math.inf, None, self._drift0
        carry_latch = min(carry_latch, self._latch_cap)
        self._latch_cap = math.inf
        latch = np.maximum.accumulate(np.concatenate(([carry_latch], rel)))[1:]
        reset = fast.any(axis=1) | (latch > t)
        y = play(x, reset, carry_y, self._half)

        z = self._normals(k0 - self._k_origin, k1 - self._k_origin)
        drift = self._drift_chunk(carry_drift, z[:, 3:6])
        temp = p.temp_value + p.temp_drift * (t - self._k_origin * self.dt)
        out = triad_errors(y, self._gain, p.k2, p.bias)
        if p.bias_tc.any():
            out = out + (temp - p.temp_reference)[:, None] * p.bias_tc
        if p.drift_model != "none":
            out = out + drift
        if self._sigma > 0:
            out = out + self._sigma * z[:, 0:3]
        if p.lsb > 0:
            out = np.round(out / p.lsb) * p.lsb
        if p.temp_resolution > 0:
            temp = np.round(temp / p.temp_resolution) * p.temp_resolution

        def cat(a, b):
            return b if a.shape[0] == 0 else np.concatenate((a, b))

        self._t = cat(self._t, t)
        self._out = cat(self._out, out)
        self._temp = cat(self._temp, temp)
        self._gyro = cat(self._gyro, gyro)
        self._y = cat(self._y, y)
        self._drift = cat(self._drift, drift)
        self._latch = cat(self._latch, latch)
        self._ke = k1
        assert self._t.shape[0] == self._ke - self._kb and n > 0

    def _drift_chunk(self, b_prev: np.ndarray, w: np.ndarray) -> np.ndarray:
        p = self.params
        n = w.shape[0]
        if p.drift_model == "random-walk":
            return b_prev + np.cumsum(w * (p.random_walk * math.sqrt(self.dt)), axis=0)
        if p.drift_model == "gauss-markov":
            # b[j] = φ b[j-1] + e[j], solved in closed form over sub-blocks short enough that φ^-j
            # stays well inside float range.
            e = w * (p.drift_sigma * math.sqrt(1.0 - self._phi ** 2))
            out = np.empty_like(e)
            step = max(1, int(20.0 * p.drift_tau / self.dt))
            b = np.asarray(b_prev, dtype=float)
            for a in range(0, n, step):
                m = min(step, n - a)
                j = np.arange(m)
                pw = self._phi ** j
                acc = np.cumsum(e[a:a + m] / pw[:, None], axis=0)
                out[a:a + m] = pw[:, None] * (self._phi * b + acc)
                b = out[a + m - 1]
            return out
        return np.zeros((n, 3))
