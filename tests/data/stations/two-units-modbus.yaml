# Two units on the lab's Modbus table, each IMU on its own serial link: the emulator run of several
# units (tests/drivers/test_emulators_units.py).
tiltlab: 1
station: two-units-modbus
title: the lab's Modbus table with two triads on serial lines (emulated)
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
imus:
  left:
    unit: SN-L1
    driver: serial
    port: socket://127.0.0.1:5030   # TILTLAB_IMU_PORT_LEFT overrides it
    format: binary
    stale_after: 0.5 s
    mounting: {x: +x, y: +y, z: +z}
    output: gravity-vector
    rate: 200 Hz
    resolution: 10 ug
    noise: {density: 2 ug/sqrt(Hz)}
  right:
    unit: SN-R2
    driver: serial
    port: socket://127.0.0.1:5031   # TILTLAB_IMU_PORT_RIGHT overrides it
    format: ascii
    stale_after: 0.5 s
    mounting: {x: -x, y: -y, z: +z}
    output: gravity-vector
    rate: 100 Hz
    resolution: 5 ug
    noise: {density: 1 ug/sqrt(Hz)}
