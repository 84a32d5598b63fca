"""`imu.calibration: FILE` in a station: the IMU's readings corrected by a calibration (docs/calibration.md).

FILE (relative to the station file) is a run folder's calibration.json, or its result.json, whose
`calibration` holds K0, s, M and K2 (engine/model/calibration_fit.py). Every batch the driver reads is then
corrected sample by sample, a = K1⁻¹·(y − K0 − K2 ∘ a²) (`calibration.correct`), before the runtime
sees it, so samples.rec, the live signals and the reports all hold corrected values. Any IMU driver
is wrapped the same way; the run's journal names the file and its SHA-256 beside the driver.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError
from tiltlab.engine.model.station import Station

KEY = "calibration"


def calibration_path(station: Station) -> Path | None:
    """The file `imu.calibration` names (marking the key as read), or None."""
    s = station.imu
    s.used.add(KEY)
    if not s.has(KEY):
        return None
    raw = s.raw(KEY)
    if not isinstance(raw, str) or not raw.strip():
        raise s.error(KEY, "E211", "imu.calibration: expected the path of a calibration.json",
                      "e.g. calibration: ../runs/20261215T040859Z-calibration-tumble/calibration.json")
    copy = station.copies.get("imu_calibration")  # a run folder's copy of the file (run_folder.STATION_INPUTS)
    if copy is not None:
        return Path(copy)
    p = Path(raw)
    return p if p.is_absolute() else Path(station.file).parent / p


def load_station_calibration(station: Station):
    """(K0, K1, K2, path, sha256) of the station's calibration, or None; E211 with file:line:col if unusable."""
    path = calibration_path(station)
    if path is None:
        return None
    from tiltlab.engine.model import calibration_fit  # start-up: see CalibratedImu

    try:
        bias, k1, k2 = calibration_fit.load_file(path)
        sha = hashlib.sha256(path.read_bytes()).hexdigest()
    except (OSError, ValueError) as e:
        why = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        loc = station.imu.loc_of(KEY)
        raise DiagnosticError(Diagnostic.at(loc, "error", "E211", f"imu.calibration: {path}: {why}",
                                            "name a calibration.json written by a `calibrate:` run")) from None
    return bias, k1, k2, path, sha


class CalibratedImu:
    """engine.core.devices.Imu: another IMU's readings, corrected by a calibration."""

    def __init__(self, inner, bias, k1, k2, path: Path, sha256: str):
        # engine/model/calibration_fit.py (numpy, the fit) only where a calibration is read or applied:
        # `tiltlab check` validates every station through this module and never needs it
        from tiltlab.engine.model import calibration_fit  # start-up: as said above

        self._correct = calibration_fit.correct
        self.calibrated_from = inner
        self.bias, self.k1, self.k2 = bias, k1, k2
        self.calibration_file = str(path)
        self.calibration_sha256 = sha256
        self.name = getattr(inner, "name", "imu")
        self.version = getattr(inner, "version", "")

    def read(self):
        batch = self.calibrated_from.read()
        if len(batch) == 0:
            return batch
        return replace(batch, accel=self._correct(batch.accel, self.bias, self.k1, self.k2))

    def start(self) -> None:
        self.calibrated_from.start()

    def stop(self) -> None:
        self.calibrated_from.stop()

    def alive(self) -> bool:
        return self.calibrated_from.alive()

    def close(self) -> None:
        self.calibrated_from.close()

    def __getattr__(self, name):  # extras of the wrapped driver (stall, connect, …)
        return getattr(self.__dict__["calibrated_from"], name)


def apply_calibration(station: Station, imu):
    """`imu` itself, or wrapped in CalibratedImu when the station names a calibration."""
    cal = load_station_calibration(station)
    if cal is None:
        return imu
    return CalibratedImu(imu, *cal)
