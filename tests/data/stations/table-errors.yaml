# Test station of the table's own errors (docs/model.md, "The table's errors"): the paper's chain with a
# 10 ug dead band and white noise only (2 ug/sqrt(Hz): 0.45 ug on a 20 s before/after difference), on a
# table whose step repeatability (0.1 arcsec: 0.69 ug on a 10 urad step's increment) outweighs that
# noise. `table.sim.errors` is the simulator's truth, `table.errors` what the lab declares: the same
# values, each with its 1-sigma uncertainty (tests/reports/test_table_error_truth.py, bench/bench_table_errors.py).
tiltlab: 1
station: table-errors
title: Paper chain, 10 ug triad on a table with declared errors (truth test)
scan_period: 10 ms
safe_state: [stop, hold]
table:
  driver: sim
  settle: 2 s
  sim:                          # the simulator only (docs/stations.md, "Simulated drivers")
    settle_tau: 0.2 s           # time constant of the servo's ringing after arrival
    settle_freq: 4 Hz
    overshoot: 2 %              # of the move, capped at max_overshoot
    max_overshoot: 5 arcsec
    tolerance: 0.5 arcsec       # in-position window ...
    dwell: 0.1 s                # ... held this long
    errors:                     # the truth
      step_repeatability: 0.1 arcsec
      tilt: {x: 20 arcsec, y: -10 arcsec}
      non_orthogonality: {outer_middle: 15 arcsec, middle_inner: -8 arcsec}
      angle_error:
        inner: [{harmonic: 1, amplitude: 2 arcsec, phase: 30 deg}, {harmonic: 2, amplitude: 0.5 arcsec, phase: 0 deg}]
  errors:                       # what the lab declares: the truth, each term with its 1-sigma uncertainty
    step_repeatability: 0.1 arcsec
    tilt: {x: 20 arcsec, y: -10 arcsec, u: 5 arcsec}
    non_orthogonality: {outer_middle: 15 arcsec, middle_inner: -8 arcsec, u: 5 arcsec}
    angle_error:
      inner: [{harmonic: 1, amplitude: 2 arcsec, phase: 30 deg, u: 0.5 arcsec}, {harmonic: 2, amplitude: 0.5 arcsec, phase: 0 deg, u: 0.2 arcsec}]
    local_g_uncertainty: 1 ug
  frames:
    outer:  {axis: z, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    middle: {axis: x, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    inner:  {axis: y, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
imu:
  driver: sim
  mounting: {x: +x, y: +y, z: +z}
  output: gravity-vector        # the paper's eq. (2): the gravity vector (0, 0, -g) seen in the body frame
  local_g: 9.80665 m/s^2
  rate: 200 Hz
  resolution: 10 ug
  noise:
    density: 2 ug/sqrt(Hz)
  sim:                          # the simulator only (docs/stations.md, "Simulated drivers")
    breakaway_rate: 1 deg/s     # faster table motion re-centres the resolution dead band
    bias: {x: 35 ug, y: -22 ug, z: 48 ug}
    bias_tc: {x: 2 ug/degC, y: -1.5 ug/degC, z: 3 ug/degC}
    scale_factor: {x: 120 ppm, y: -80 ppm, z: 60 ppm}
    misalignment: {xy: 8 arcsec, xz: -5 arcsec, yx: 4 arcsec, yz: 6 arcsec, zx: -7 arcsec, zy: 3 arcsec}
    temperature: {value: 25 degC, drift: 0.05 degC/h, reference: 25 degC, resolution: 0.01 degC}
    lsb: 0.01 ug
