"""`tiltlab emulate SERVICE...`: emulated hardware on loopback, running the simulator's physics.

    tiltlab emulate table-modbus imu --pty --station procedures/stations/lab-modbus.yaml
    tiltlab emulate table-scpi imu --station procedures/stations/lab-scpi.yaml
    tiltlab emulate table-acutrol --dialect act2000 --station procedures/stations/lab-acutrol.yaml

Services: `table-modbus`, `table-scpi`, `table-acutrol` (at most one table) and `imu`. Several services in one process
share one simulated turntable, so the IMU sees the pose the table emulator is commanded to. On
start-up one line per service gives its address (`table-modbus 127.0.0.1:5020`,
`table-scpi socket://127.0.0.1:5025`, `table-acutrol socket://127.0.0.1:9878`, `imu /dev/pts/7` or `imu socket://127.0.0.1:5030`), then
`control 127.0.0.1:PORT` (the fault-injection channel) and `ready`; a test reads these lines.
Faults can also be scheduled from the command line (--fault-after, --kill-after, ...).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

import click

from tiltlab.engine.app.sched_fifo import FifoRefused, enter
from tiltlab.engine.cli.main import report_errors

SERVICES = ("table-modbus", "table-scpi", "table-acutrol", "imu")
SHUTDOWN_BUDGET = 0.5  # s from SIGTERM / Ctrl-C to the servers given up on


def _default_station() -> Path | None:
    # procedures/stations/ of the current folder (the help's relative default), then of the source
    # tree an editable install runs from; `pip install .` ships no procedures/.
    for here in (Path.cwd() / "procedures" / "stations",
                 Path(__file__).resolve().parents[2] / "procedures" / "stations"):
        for name in ("lab-modbus.yaml", "paper.yaml"):
            if (here / name).is_file():
                return here / name
    return None


@click.command(name="emulate", help=(
    "Serve an emulated turntable (table-modbus, table-scpi or table-acutrol) and/or IMU (imu) on loopback, running the "
    "simulator's physics in real time; services in one process share one simulated table. Prints one "
    "line per service with its address, the control channel's address, and 'ready'.\n\n"
    "Example: tiltlab emulate table-modbus imu --pty --station procedures/stations/lab-modbus.yaml"))
@click.argument("services", nargs=-1, required=True, type=click.Choice(SERVICES))
@click.option("--station", "station_path", type=click.Path(dir_okay=False), default=None,
              help="Station file: its frames, IMU model and sim sections are the physics; its register map / "
                   "SCPI axes / IMU format are what the emulators speak. Default: procedures/stations/lab-modbus.yaml.")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to bind (loopback unless you mean it).")
@click.option("--port", type=int, default=None,
              help="Table port (default 5020 Modbus, 5025 SCPI, 9878 ACUTROL; 0 = any free port).")
@click.option("--imu-port", type=int, default=5030, show_default=True, help="IMU TCP port when not on a pty (0 = any).")
@click.option("--pty", "imu_pty", is_flag=True, help="Stream the IMU on a pty instead of a TCP port.")
@click.option("--scpi-pty", is_flag=True, help="Serve the SCPI or ACUTROL table on a pty instead of a TCP port.")
@click.option("--dialect", type=click.Choice(["acl3000", "act2000"]), default=None,
              help="table-acutrol: the controller's language (default: the station's table.dialect, else acl3000).")
@click.option("--framing", type=click.Choice(["prefixed-le", "prefixed-be", "line"]), default=None,
              help="table-acutrol: the reply framing (default: the station's table.framing, else prefixed-le).")
@click.option("--interlock-open-after", type=float, default=None,
              help="table-acutrol: open the hardware interlock of --interlock-axis after S seconds.")
@click.option("--interlock-axis", type=int, default=1, show_default=True, help="The axis --interlock-open-after opens.")
@click.option("--rtu", is_flag=True, help="Serve the Modbus table as RTU on a pty pair (prints the driver's end).")
@click.option("--format", "fmt", type=click.Choice(["ascii", "ascii-gyro", "binary"]), default=None,
              help="IMU frame format (default: the station's imu.format, else binary).")
@click.option("--control-port", type=int, default=0, show_default=True, help="Fault-injection channel port (0 = any).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--corrupt", type=float, default=0.0, help="Corrupt each IMU byte with this probability (e.g. 0.01).")
@click.option("--fault-after", type=float, default=None, help="Raise the table's fault bit after S seconds.")
@click.option("--fault-reason", default="emulated amplifier fault", show_default=True)
@click.option("--stall-after", type=float, default=None, help="The IMU stops sending after S seconds.")
@click.option("--stall-for", type=float, default=None, help="... and resumes S seconds later (default: never).")
@click.option("--drop-after", type=float, default=None, help="Drop the table link after S seconds.")
@click.option("--drop-for", type=float, default=2.0, show_default=True, help="How long the dropped link refuses connections.")
@click.option("--kill-after", type=float, default=None, help="Shut the table server down for good after S seconds.")
@click.option("--duration", type=float, default=None, help="Exit after S seconds (default: run until Ctrl-C / SIGTERM).")
@click.option("--record", type=click.Path(dir_okay=False), default=None,
              help="On exit, write every IMU sample sent (seq, accel in g) to this .npz file (for tests).")
@click.option("--sched-fifo", type=click.IntRange(1, 99), metavar="PRIO",
              help="Serve under SCHED_FIFO at priority PRIO (1-99; 10 is plenty), every service thread; refused "
                   "with exit status 1 if the system does not allow it (docs/runtime.md).")
@report_errors
def command(services, station_path, host, port, imu_port, imu_pty, scpi_pty, dialect, framing, interlock_open_after,
            interlock_axis, rtu, fmt, control_port, seed, corrupt,
            fault_after, fault_reason, stall_after, stall_for, drop_after, drop_for, kill_after, duration, record,
            sched_fifo):
    # start-up: the emulators' modules (numpy, asyncio) load once the arguments are good, not for --help
    import numpy as np

    from tiltlab.drivers.emulators import (
        ControlServer,
        EmulatedStation,
        ImuStreamer,
        ModbusTableServer,
        ScpiTableServer,
    )
    from tiltlab.drivers.modbus_table import ModbusConfig
    from tiltlab.drivers.scpi_table import ScpiConfig
    from tiltlab.drivers.serial_imu import SerialImuConfig
    from tiltlab.engine.model.station import load_station

    services = list(dict.fromkeys(services))
    tables = [s for s in services if s.startswith("table-")]
    if len(tables) > 1:
        raise click.UsageError("one table per emulator process (table-modbus, table-scpi or table-acutrol)")
    if station_path is None:
        default = _default_station()
        if default is None:
            raise click.UsageError("no default station found; give --station FILE")
        station_path = str(default)
    station = load_station(station_path)
    if record and station.multi_unit:
        raise click.UsageError("--record keeps one IMU's frames: not for a station with several units (imus:)")
    if not 0 <= corrupt <= 1:
        raise click.UsageError("--corrupt is a probability between 0 and 1")
    if sched_fifo is not None:
        # before any server starts: their threads inherit the policy of this one (engine/app/sched_fifo.py)
        try:
            enter(sched_fifo)
        except FifoRefused as e:
            raise click.ClickException(f"--sched-fifo {sched_fifo}: {e}; nothing was served") from None

    emu = EmulatedStation(station, seed=seed, with_imu="imu" in services)
    started = []

    def announce(line: str) -> None:
        click.echo(line)
        sys.stdout.flush()

    try:
        if "table-modbus" in services:
            rmap, device_port = None, 5020
            if station.table_driver == "modbus":
                cfg = ModbusConfig.from_settings(station.table)
                rmap, device_port = cfg.registers, int(cfg.port) if cfg.transport == "tcp" else 5020
            srv = ModbusTableServer(emu, rmap, host=host, port=device_port if port is None else port,
                                    transport="rtu" if rtu else "tcp").start()
            started.append(srv)
            announce(f"table-modbus {srv.client_port}")
        if "table-scpi" in services:
            axes = None
            if station.table_driver == "scpi":
                axes = ScpiConfig.from_settings(station.table).axes
            srv = ScpiTableServer(emu, host=host, port=5025 if port is None else port, pty=scpi_pty, axes=axes).start()
            started.append(srv)
            announce(f"table-scpi {srv.url}")
        if "table-acutrol" in services:
            from tiltlab.drivers.acutrol_emulator import AcutrolServer

            axes = None
            if station.table_driver == "acutrol":
                from tiltlab.drivers.acutrol.table import AcutrolConfig

                cfg = AcutrolConfig.from_settings(station.table)
                axes, dialect, framing = cfg.axes, dialect or cfg.dialect, framing or cfg.framing
            srv = AcutrolServer(emu, dialect or "acl3000", framing or "prefixed-le", host=host,
                                port=9878 if port is None else port, pty=scpi_pty, axes=axes).start()
            started.append(srv)
            announce(f"table-acutrol {srv.url}")
        if "imu" in services and station.multi_unit:
            # a station with several units: a stream per unit, each on its own port (--imu-port + k,
            # or any free one with --imu-port 0), announced as `imu-NAME URL`
            for k, view in enumerate(station.units):
                unit_fmt = fmt or (SerialImuConfig.from_settings(view.imu).format if view.imu_driver == "serial"
                                   else "binary")
                unit_streamer = ImuStreamer(emu, fmt=unit_fmt, pty=imu_pty, host=host,
                                            port=imu_port + k if imu_port else 0, unit=view.unit_name).start()
                started.append(unit_streamer)
                announce(f"imu-{view.unit_name} {unit_streamer.url}")
        elif "imu" in services:
            if fmt is None:
                fmt = "binary"
                if station.imu_driver == "serial":
                    fmt = SerialImuConfig.from_settings(station.imu).format
            streamer = ImuStreamer(emu, fmt=fmt, pty=imu_pty, host=host, port=imu_port)
            if record:
                streamer.record = []
            streamer.start()
            started.append(streamer)
            announce(f"imu {streamer.url}")
        ctl = ControlServer(emu, host=host, port=control_port).start()
        started.append(ctl)
        announce(f"control {ctl.host}:{ctl.port}")
    except OSError as e:
        for s in started:
            s.stop()
        raise click.ClickException(f"cannot serve: {e}") from None

    if corrupt:
        emu.apply(f"corrupt {corrupt}")
    schedule = []
    if fault_after is not None:
        schedule.append((fault_after, f"fault {fault_reason}"))
    if stall_after is not None:
        schedule.append((stall_after, "stall on"))
        if stall_for is not None:
            schedule.append((stall_after + stall_for, "stall off"))
    if drop_after is not None:
        schedule.append((drop_after, f"drop table {drop_for}"))
    if kill_after is not None:
        schedule.append((kill_after, "kill table"))
    if interlock_open_after is not None:
        schedule.append((interlock_open_after, f"interlock open {interlock_axis}"))
    for at, cmd in schedule:
        t = threading.Timer(at, emu.apply, args=(cmd,))
        t.daemon = True
        t.start()
    announce(f"# station {station.name} ({station_path}); faults: "
             + (", ".join(f"{c} at {a:g} s" for a, c in schedule) or "none") + (f"; corrupt {corrupt:g}" if corrupt else "")
             + (f"; SCHED_FIFO {sched_fifo}" if sched_fifo else "")
             + (f"; acutrol {srv.controller.dialect} {srv.framing}" if "table-acutrol" in services else ""))
    announce("ready")

    stop = threading.Event()

    def on_signal(sig, _frame):
        stop.set()
        signal.signal(sig, signal.SIG_DFL)  # a second Ctrl-C / SIGTERM ends the process at once

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    t_end = None if duration is None else time.monotonic() + duration
    while not stop.is_set():
        if t_end is not None and time.monotonic() >= t_end:
            break
        stop.wait(0.1)
    # Exit promptly whatever the servers are doing (a parked request, a client that will not let
    # go): they stop in a daemon thread given SHUTDOWN_BUDGET, and the process ends after it anyway.
    stopper = threading.Thread(target=lambda: [s.stop() for s in reversed(started)], name="emulate-stop", daemon=True)
    stopper.start()
    stopper.join(SHUTDOWN_BUDGET)
    if record and "imu" in services and not station.multi_unit:
        rec = streamer.record or [(np.empty(0, np.int64), np.empty((0, 3)))]
        np.savez(record, seq=np.concatenate([r[0] for r in rec]), accel=np.concatenate([r[1] for r in rec]))
