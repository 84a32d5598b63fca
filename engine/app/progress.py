"""What `tiltlab run` shows while a run goes (docs/console.md, "In the terminal").

- On a terminal: a progress bar (step, percentage, elapsed, ETA) and a two-line live view (pose;
  IMU reading), each line cut to the terminal's width, so an 80-column terminal shows every field.
- Anywhere else (a pipe, a log file, CI): a plain progress line at each step change and at most
  every `LineProgress.every_s` (10 s) of wall time in between, so a long dwell is never silent.

`Fanout` hands the runtime's Observer calls to several observers (the display, the run history's
indexer, the live station page), each at its own tick rate; one that fails is dropped alone, with a
warning, and the others go on.
"""

from __future__ import annotations

import math
import sys
import time

from tiltlab.engine.app.step_text import step_text

FRAMES = ("outer", "middle", "inner")


def hms(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "-:--:--"
    m, s = divmod(int(round(max(seconds, 0.0))), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}"


def fit(text: str, width: int) -> str:
    """`text` cut to `width` columns, with an ellipsis when cut."""
    if width <= 0:
        return ""
    return text if len(text) <= width else text[: max(width - 1, 0)] + "…"


class Estimate:
    """Progress and ETA of a run from the checker's duration estimate (station time) and the pace
    seen so far (station seconds per wall second: 1 in real time, thousands in virtual time)."""

    def __init__(self, proc, duration_s: float | None, first_step: int = 1):
        """`duration_s`: the estimate of the steps from `first_step` on (a resume: those it has left).
        Station time counts from the first record seen, or in a resume from its first step's start:
        the move back to that step's pose comes before it, and is in no estimate."""
        self.n = len(proc.steps)
        self.duration = duration_s if duration_s and duration_s > 0 else None
        self.t0: float | None = None
        self.wall0: float | None = None
        self.t = 0.0
        self.step = first_step if first_step > 1 else 0  # a resume's move back belongs to its first step
        self.waiting = first_step > 1  # a resume's clock starts with its first step
        self.finished = False  # the run completed: 100 %, whatever the estimate said

    def seen(self, t: float) -> None:
        if self.t0 is None and not self.waiting:
            self.t0, self.wall0 = t, time.perf_counter()
        self.t = t

    @property
    def elapsed(self) -> float:
        return 0.0 if self.t0 is None else self.t - self.t0

    @property
    def fraction(self) -> float:
        if self.finished:
            return 1.0
        if self.duration:
            return min(1.0, self.elapsed / self.duration)
        return min(1.0, max(self.step - 1, 0) / max(self.n, 1))

    def eta_wall(self) -> float | None:
        """Wall seconds left, at the pace seen so far; None before there is a pace to go by."""
        if self.finished:
            return 0.0
        if self.wall0 is None:
            return None
        wall = time.perf_counter() - self.wall0
        if not self.duration:
            done = self.fraction
            return wall * (1 - done) / done if done > 0 else None
        if self.elapsed <= 0 or wall <= 0:
            return None
        return max(self.duration - self.elapsed, 0.0) * wall / self.elapsed


def pose_line(img) -> str:
    pose = "  ".join(f"{f} {math.degrees(a):+.5f}°" for f, a in zip(FRAMES, (img.outer, img.middle, img.inner)))
    return f"t {img.t:9.1f} s  {pose}"


def imu_line(img) -> str:
    if img.imu_on and img.samples:
        return (f"x {img.ax:+.7f}  y {img.ay:+.7f}  z {img.az:+.7f} g  {img.temp:.2f} °C  "
                f"{img.samples} samples")
    return "IMU off"


class LineProgress:
    """The plain progress line for output that is not a terminal (module docstring)."""

    every_s = 10.0
    tick_every = 32
    tick_seconds = 0.1  # only a clock check: the lines themselves come every `every_s`

    def __init__(self, proc, duration_s, echo=None, width: int = 80, first_step: int = 1):
        self.est = Estimate(proc, duration_s, first_step)
        self.proc = proc
        self.echo = echo or (lambda s: print(s, flush=True))
        self.width = width
        self.text = ""
        self._last = -math.inf

    def line(self) -> str:
        """`progress: 25% step 3/8 0:01:02/0:04:00 ETA 0:00:03: measure: step …` (station times; the
        ETA in wall time at the pace so far), cut to the width."""
        e = self.est
        total = f"/{hms(e.duration)}" if e.duration else ""
        head = (f"progress: {e.fraction * 100:.0f}% step {e.step}/{e.n} {hms(e.elapsed)}{total} "
                f"ETA {hms(e.eta_wall())}")
        return fit(head + (f": {self.text}" if self.text else ""), self.width)

    def _say(self) -> None:
        self._last = time.perf_counter()
        self.echo(self.line())

    def state(self, old, new, reason) -> None:
        if new == "completed":  # the last line of a completed run says so, not the estimate's 80 %
            self.est.finished, self.est.step, self.text = True, self.est.n, "completed"
            self._say()

    def step_end(self, step) -> None: ...

    def event(self, rec) -> None:
        # every journal record carries the station time: a step's line has its own start time even
        # when no tick came between (a virtual-time run is over before the first 0.1 s of wall time)
        if isinstance(rec.get("t"), (int, float)):
            self.est.seen(float(rec["t"]))

    def step_start(self, step) -> None:
        self.est.step, self.est.waiting, self.text = step.index, False, step_text(step.text, self.proc)
        self._say()

    def tick(self, ex) -> None:
        self.est.seen(ex.img.t)
        if time.perf_counter() - self._last >= self.every_s:
            self._say()


class BarDisplay:
    """The terminal's bar and live lines (rich). `events` is the observer that prints the event
    lines (steps, faults, measurements) above the bar."""

    tick_every = 32
    tick_seconds = 0.1
    BAR = 16

    def __init__(self, proc, duration_s, console, events, first_step: int = 1):
        # start-up: rich only for a terminal's bar (output to a pipe gets LineProgress)
        from rich.console import Group
        from rich.live import Live
        from rich.progress import BarColumn, Progress, TextColumn
        from rich.text import Text

        self.console = console
        self.events = events
        self.proc = proc
        self.est = Estimate(proc, duration_s, first_step)
        # the step's text as written: rich's markup would print "[bold]" in it as a style, drop "[x, y]"
        # and raise on "[/x]"
        self.progress = Progress(TextColumn("{task.description}", markup=False), BarColumn(bar_width=self.BAR),
                                 TextColumn("{task.fields[tail]}", markup=False), console=console, auto_refresh=False)
        self.task = self.progress.add_task("starting", total=1.0, tail="")
        self.line = Text("", no_wrap=True, overflow="crop")
        self.live = Live(Group(self.progress, self.line), console=console, refresh_per_second=8, transient=False)
        self.step_text = "starting"

    def __enter__(self):
        self.live.__enter__()
        return self

    def __exit__(self, *exc):
        self.live.__exit__(*exc)

    def _width(self) -> int:
        return max(int(self.console.width) - 1, 20)

    def bar_lines(self) -> tuple[str, str]:
        """(description, tail) of the bar's line, sized so that the whole line fits the width."""
        e = self.est
        tail = f"{e.fraction * 100:3.0f}% {hms(e.elapsed)} ETA {hms(e.eta_wall())}"
        room = self._width() - self.BAR - len(tail) - 2
        return fit(f"{e.step}/{e.n} {self.step_text}", room).ljust(max(room, 0)), tail

    def _refresh(self) -> None:
        desc, tail = self.bar_lines()
        self.progress.update(self.task, description=desc, completed=self.est.fraction, tail=tail)
        self.live.refresh()

    def state(self, old, new, reason) -> None:
        self.events.state(old, new, reason)
        if new == "completed":
            self.est.finished, self.est.step = True, self.est.n
            self._refresh()

    def event(self, rec) -> None:
        self.events.event(rec)
        if isinstance(rec.get("t"), (int, float)):
            self.est.seen(float(rec["t"]))

    def step_start(self, step) -> None:
        self.events.step_start(step)
        self.est.step, self.est.waiting, self.step_text = step.index, False, step_text(step.text, self.proc)
        self._refresh()

    def step_end(self, step) -> None:
        self.events.step_end(step)

    def tick(self, ex) -> None:
        img = ex.img
        self.est.seen(img.t)
        w = self._width()
        # two short lines rather than one that wraps on an 80-column terminal
        self.line.plain = fit(pose_line(img), w) + "\n" + fit(imu_line(img), w)
        self._refresh()


class Fanout:
    """Several observers as one (module docstring)."""

    def __init__(self, *observers, warn=None):
        self.members = [o for o in observers if o is not None]
        self.warn = warn or (lambda msg: print(msg, file=sys.stderr))
        self.tick_every = max(1, min((int(getattr(o, "tick_every", 32)) for o in self.members), default=32))
        self.tick_seconds = min((float(getattr(o, "tick_seconds", 0.1)) for o in self.members), default=0.1)
        self._last = {id(o): -math.inf for o in self.members}

    def _call(self, method: str, *args) -> None:
        for o in list(self.members):
            fn = getattr(o, method, None)
            if fn is None:
                continue
            try:
                fn(*args)
            except Exception as e:
                self.drop(o, e)

    def drop(self, o, e) -> None:
        if o in self.members:
            self.members.remove(o)
            self.warn(f"warning: {type(o).__name__} failed and was turned off ({type(e).__name__}: {e})")

    def open_run(self, run_dir) -> None:
        self._call("open_run", run_dir)

    def state(self, old, new, reason) -> None:
        self._call("state", old, new, reason)

    def step_start(self, step) -> None:
        self._call("step_start", step)

    def step_end(self, step) -> None:
        self._call("step_end", step)

    def event(self, rec) -> None:
        self._call("event", rec)

    def tick(self, ex) -> None:
        now = time.perf_counter()
        for o in list(self.members):
            if not hasattr(o, "tick") or now - self._last[id(o)] < float(getattr(o, "tick_seconds", 0.1)):
                continue
            self._last[id(o)] = now
            try:
                o.tick(ex)
            except Exception as e:
                self.drop(o, e)
