# The rate table of procedures/stations/rate-table.yaml behind the Modbus TCP controller of
# lab-modbus.yaml, its IMU (accelerometer and gyro triad) streaming binary frames on a serial line:
# the rate transfer over the emulators (tests/drivers/test_gyro_rate_modbus.py). Faster ramps than the
# shipped table's (600 deg/s^2), so that a shortened transfer takes seconds of wall time.
tiltlab: 1
station: rate-table-modbus
title: Three-axis rate table on Modbus TCP, accelerometer and gyro triad on a serial line (emulated)
latitude: 48.1 deg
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
    outer:  {axis: z, travel: continuous, max_rate: 300 deg/s, max_accel: 600 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    middle: {axis: x, travel: continuous, max_rate: 300 deg/s, max_accel: 600 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    inner:  {axis: y, travel: continuous, max_rate: 300 deg/s, max_accel: 600 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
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
  gyro:
    arw: 0.01 deg/sqrt(h)
    bias_instability: 0.05 deg/h
  sim:
    breakaway_rate: 1 deg/s
    bias: {x: 35 ug, y: -22 ug, z: 48 ug}
    scale_factor: {x: 120 ppm, y: -80 ppm, z: 60 ppm}
    temperature: {value: 25 degC, resolution: 0.01 degC}
    gyro:
      bias: {x: 2.5 deg/h, y: -1.8 deg/h, z: 3.2 deg/h}
      scale_factor: {x: 250 ppm, y: -180 ppm, z: 120 ppm}
      misalignment: {xy: 50 urad, xz: -30 urad, yx: 20 urad, yz: 40 urad, zx: -60 urad, zy: 10 urad}
      k2: {x: 0.5 ppm/(deg/s), y: -0.3 ppm/(deg/s), z: 0.2 ppm/(deg/s)}
      noise: 0.01 deg/sqrt(h)
      g_sensitivity: {x: 0.4 deg/h/g, y: -0.3 deg/h/g, z: 0.5 deg/h/g}
