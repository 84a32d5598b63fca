# A lab station: the paper's turntable behind an ACUTROL3000 motion controller (ACL over TCP; a
# serial device path works the same; `dialect: act2000` for an ACT2000), the triad streaming ASCII lines.
#
#   tiltlab emulate table-acutrol imu --dialect acl3000 --station procedures/stations/lab-acutrol.yaml
#
# docs/stations.md, "ACUTROL turntable", has every key, the start-up and the fault mapping; the
# `sim:` sections are the physics the emulators run.
tiltlab: 1
station: lab-acutrol
title: Three-axis turntable on an ACUTROL3000 controller over TCP, accelerometer triad on a serial line (emulated)
scan_period: 10 ms
watchdog_overruns: 20
safe_state: [stop, hold]
table:
  driver: acutrol
  dialect: acl3000
  port: socket://127.0.0.1:9878
  framing: prefixed-le
  timeout: 0.5 s
  retries: 1
  axes: {outer: 1, middle: 2, inner: 3}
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
