# The same sensor as drift-gm.yaml, its noise model declared white-only (the drift never measured).
# A strongly drifting 10 ug triad (issue 10, item 6): white 2 ug/sqrt(Hz), Gauss-Markov drift 2 ug, 600 s.
# Test station: the paper station's chain and table (procedures/stations/paper.yaml).
# Chain as in the paper's eq. (1) (Zhang et al. 2020, DOI 10.1109/ACCESS.2020.2979757).
tiltlab: 1
station: drift-gm-white
title: Paper chain, 10 ug triad with a strong Gauss-Markov drift (truth test)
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
  frames:
    outer:  {axis: z, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    middle: {axis: x, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    inner:  {axis: y, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
imu:
  driver: sim
  mounting: {x: +x, y: +y, z: +z}
  output: gravity-vector
  local_g: 9.80665 m/s^2
  rate: 200 Hz
  resolution: 10 ug
  noise:                        # white only: the lab never measured its drift
    density: 2 ug/sqrt(Hz)
  sim:
    breakaway_rate: 1 deg/s
    bias: {x: 35 ug, y: -22 ug, z: 48 ug}
    bias_tc: {x: 2 ug/degC, y: -1.5 ug/degC, z: 3 ug/degC}
    scale_factor: {x: 120 ppm, y: -80 ppm, z: 60 ppm}
    misalignment: {xy: 8 arcsec, xz: -5 arcsec, yx: 4 arcsec, yz: 6 arcsec, zx: -7 arcsec, zy: 3 arcsec}
    drift: {model: gauss-markov, sigma: 2 ug, tau: 600 s}
    temperature: {value: 25 degC, drift: 0.05 degC/h, reference: 25 degC, resolution: 0.01 degC}
    lsb: 0.01 ug
