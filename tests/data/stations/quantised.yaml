# A 7 ug triad whose output is quantised without dither: LSB 5 ug against white noise of 0.1 ug/sqrt(Hz)
# (1 ug per sample at 200 Hz), no drift; the noise model declares the white density. The x bias puts
# the input 0.24 LSB off a level, so the mean of a window is off by a pose-dependent fraction of the LSB.
# Test station: the paper station's chain and table (procedures/stations/paper.yaml).
# Chain as in the paper's eq. (1) (Zhang et al. 2020, DOI 10.1109/ACCESS.2020.2979757).
tiltlab: 1
station: quantised
title: Paper chain, 7 ug triad with a undithered 5 ug LSB (truth test)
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
  resolution: 7 ug
  lsb: 5 ug                     # the output step as the lab declares it (the checker's W466)
  noise:                        # white only: the lab never measured its drift
    density: 0.1 ug/sqrt(Hz)
    date: 2026-12-15
    source: "the simulator's white density"
  sim:
    breakaway_rate: 1 deg/s
    bias: {x: 36.2 ug, y: -22 ug, z: 48 ug}
    bias_tc: {x: 2 ug/degC, y: -1.5 ug/degC, z: 3 ug/degC}
    scale_factor: {x: 120 ppm, y: -80 ppm, z: 60 ppm}
    misalignment: {xy: 8 arcsec, xz: -5 arcsec, yx: 4 arcsec, yz: 6 arcsec, zx: -7 arcsec, zy: 3 arcsec}
    temperature: {value: 25 degC, drift: 0.05 degC/h, reference: 25 degC, resolution: 0.01 degC}
    lsb: 5 ug
