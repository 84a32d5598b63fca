# Two units on the paper's table, mounted differently, with different dead bands and noise: the
# tests of several units on one table (tests/app/test_run_units.py, tests/reports/test_units_truth.py).
tiltlab: 1
station: two-units
title: two triads on one simulated table
scan_period: 10 ms
table:
  driver: sim
  settle: 2 s
  frames:
    outer:  {axis: z, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    middle: {axis: x, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    inner:  {axis: y, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
imus:
  left:
    unit: SN-L1
    mounting: {x: +x, y: +y, z: +z}
    output: gravity-vector
    rate: 200 Hz
    resolution: 10 ug
    noise: {density: 2 ug/sqrt(Hz)}
  right:
    unit: SN-R2
    mounting: {x: -x, y: -y, z: +z}     # turned 180 deg about z: its y reads the increments reversed
    output: gravity-vector
    rate: 100 Hz
    resolution: 5 ug
    noise: {density: 1 ug/sqrt(Hz)}
