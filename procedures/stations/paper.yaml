# The simulated station of the paper (Zhang et al., IEEE Access 2020, DOI 10.1109/ACCESS.2020.2979757).
# The chain follows the paper's eq. (1), C = R_y(beta) R_x(alpha) R_z(gamma): outer about z (gamma),
# middle about x (alpha), inner about y (beta). The paper's text names middle and inner the other way
# round; docs/paper-notes.md explains why the tables and eq. (17)/(18) only follow from eq. (1).
tiltlab: 1
station: paper
title: Tri-axial turntable with a tri-axial quartz-flexure accelerometer triad (simulated, paper set-up)
scan_period: 10 ms
safe_state: [stop, hold]
table:
  driver: sim
  settle: 2 s
  sim:                          # the simulator only (docs/stations.md, "Simulated drivers")
    settle_tau: 0.2 s           # time constant of the servo's ringing after arrival
    settle_freq: 4 Hz
    overshoot: 0.1 %            # of the move, capped at max_overshoot: slews ring, arcsec steps hardly
    max_overshoot: 5 arcsec
    tolerance: 0.5 arcsec       # in-position window ...
    dwell: 0.1 s                # ... held this long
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
  resolution: 10 ug             # "the resolution of the tri-axial accelerometers are about 10 ug" (IV)
  noise:                        # the noise model of tiltlab check's and the reports' σ (docs/stations.md)
    density: 2 ug/sqrt(Hz)      # white noise (the simulator generates this)
    # fitted by procedures/noise-allan.yaml on this station (4 h hold, seed 0): the largest of the
    # three axes' fits (x 0.096 ug, 0.0143 ug/sqrt(s); y 0.034, 0.0148; z 0.12, 0.0134)
    bias_instability: 0.12 ug
    random_walk: 0.015 ug/sqrt(s)
    date: 2026-12-15
    source: "tiltlab run procedures/noise-allan.yaml (hold 4 h, seed 0), result.json noise.x/y/z"
  sim:                          # the simulator only (docs/stations.md, "Simulated drivers")
    breakaway_rate: 1 deg/s     # faster table motion re-centres the resolution dead band
    bias: {x: 35 ug, y: -22 ug, z: 48 ug}
    bias_tc: {x: 2 ug/degC, y: -1.5 ug/degC, z: 3 ug/degC}
    scale_factor: {x: 120 ppm, y: -80 ppm, z: 60 ppm}
    misalignment: {xy: 8 arcsec, xz: -5 arcsec, yx: 4 arcsec, yz: 6 arcsec, zx: -7 arcsec, zy: 3 arcsec}
    drift: {model: gauss-markov, sigma: 0.5 ug, tau: 1800 s}
    temperature: {value: 25 degC, drift: 0.05 degC/h, reference: 25 degC, resolution: 0.01 degC}
    lsb: 0.01 ug
