# A lab station: the paper's turntable behind a Modbus TCP motion controller, the accelerometer
# triad streaming binary frames on a serial line. It points at the emulators' default ports:
#
#   tiltlab emulate table-modbus imu --station procedures/stations/lab-modbus.yaml
#
# With the IMU on a pty instead (`--pty`), the emulator prints the pty's path; pass it to the driver
# with TILTLAB_IMU_PORT=/dev/pts/N (the environment overrides imu.port). TILTLAB_TABLE_PORT likewise
# overrides table.port. The `sim:` sections are the physics the emulators run (a real station does
# not need them); docs/stations.md, "Hardware drivers", documents every key.
tiltlab: 1
station: lab-modbus
title: Three-axis turntable on Modbus TCP, accelerometer triad on a serial line (emulated)
scan_period: 10 ms
watchdog_overruns: 20
safe_state: [stop, hold]
table:
  driver: modbus
  transport: tcp
  host: 127.0.0.1
  port: 5020
  device_id: 1
  timeout: 0.25 s
  retries: 2
  registers:
    word_order: big             # float32 high word first (ABCD)
    command: 0
    status: 1
    fault_code: 2
    fault_text: 40
    bits: {enabled: 0, in_position: 1, fault: 2, moving: 3}
    frames:
      outer:  {setpoint: 10, rate: 12, command: 14, position: 16, status: 18}
      middle: {setpoint: 20, rate: 22, command: 24, position: 26, status: 28}
      inner:  {setpoint: 30, rate: 32, command: 34, position: 36, status: 38}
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
  format: binary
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
