# A lab station: the paper's turntable behind an Acutrol-style controller on an ASCII command line
# (here over TCP; a serial device path works the same), the triad streaming ASCII lines.
#
#   tiltlab emulate table-scpi imu --station procedures/stations/lab-scpi.yaml
#
# With `--pty` the IMU's pty path is printed; pass it with TILTLAB_IMU_PORT=/dev/pts/N. The `sim:`
# sections are the physics the emulators run. docs/stations.md, "Hardware drivers", has every key.
tiltlab: 1
station: lab-scpi
title: Three-axis turntable on an SCPI/Acutrol command line, accelerometer triad on a serial line (emulated)
scan_period: 10 ms
watchdog_overruns: 20
safe_state: [stop, hold]
table:
  driver: scpi
  port: socket://127.0.0.1:5025
  timeout: 0.5 s
  retries: 1
  axes: {outer: 1, middle: 2, inner: 3}
  commands:
    mode_position: ":M:P {axis}"
    move_to: ":D:P {axis},{deg:.7f}"
    move_by: ":D:I {axis},{deg:.7f}"
    rate: ":L:R {axis},{rate:.6f}"
    position: ":R:P? {axis}"
    status: ":R:S? {axis}"
    interlock: ":R:I?"
    fault_reason: ":R:F?"
    enable: ":I:C {axis}"
    disable: ":I:O {axis}"
    stop: ":A {axis}"
    hold: ":H {axis}"
    clear_fault: ":C:F"
    error: ":SYST:ERR?"
  status_bits: {enabled: 0, in_position: 1, fault: 2, moving: 3}
  settle: 2 s
  sim:
    settle_tau: 0.2 s
    settle_freq: 4 Hz
    overshoot: 2 %
    max_overshoot: 5 arcsec
    tolerance: 0.5 arcsec
    dwell: 0.1 s
  frames:
    outer:  {axis: z, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    middle: {axis: x, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    inner:  {axis: y, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
imu:
  driver: serial
  port: socket://127.0.0.1:5030
  baud: 921600
  format: ascii
  stale_after: 0.5 s
  mounting: {x: +x, y: +y, z: +z}
  output: gravity-vector
  local_g: 9.80665 m/s^2
  rate: 200 Hz
  resolution: 10 ug
  noise:
    density: 2 ug/sqrt(Hz)
  sim:
    breakaway_rate: 1 deg/s
    bias: {x: 35 ug, y: -22 ug, z: 48 ug}
    scale_factor: {x: 120 ppm, y: -80 ppm, z: 60 ppm}
    temperature: {value: 25 degC, resolution: 0.01 degC}
