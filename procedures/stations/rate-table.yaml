# A simulated three-axis rate table with a full IMU on it: the accelerometer triad and a
# tactical-grade gyro triad (docs/gyro.md). The table turns continuously on every frame; the station
# says where it is (`latitude`), since its gyros at rest read the earth's rate, 15.041 deg/h turned
# into the local vertical and north (x north, y west, z up at zero on every frame).
tiltlab: 1
station: rate-table
title: Three-axis rate table with an accelerometer and gyro triad (simulated)
scan_period: 10 ms
safe_state: [stop, hold]
latitude: 48.1 deg
table:
  driver: sim
  settle: 2 s
  sim:
    settle_tau: 0.2 s
    settle_freq: 4 Hz
    overshoot: 0.1 %
    max_overshoot: 5 arcsec
    tolerance: 0.5 arcsec
    dwell: 0.1 s
  frames:
    outer:  {axis: z, travel: continuous, max_rate: 300 deg/s, max_accel: 100 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    middle: {axis: x, travel: continuous, max_rate: 300 deg/s, max_accel: 100 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    inner:  {axis: y, travel: continuous, max_rate: 300 deg/s, max_accel: 100 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
imu:
  driver: sim
  mounting: {x: +x, y: +y, z: +z}
  output: specific-force
  rate: 200 Hz
  resolution: 0 ug
  noise:
    density: 20 ug/sqrt(Hz)
  gyro:                         # the unit's gyro triad: its declared noise (docs/gyro.md)
    arw: 0.01 deg/sqrt(h)
    bias_instability: 0.05 deg/h
  sim:
    bias: {x: 40 ug, y: -25 ug, z: 60 ug}
    scale_factor: {x: 150 ppm, y: -90 ppm, z: 70 ppm}
    gyro:                       # the simulator's gyro errors (docs/stations.md, "The triad")
      bias: {x: 2.5 deg/h, y: -1.8 deg/h, z: 3.2 deg/h}
      scale_factor: {x: 250 ppm, y: -180 ppm, z: 120 ppm}
      misalignment: {xy: 50 urad, xz: -30 urad, yx: 20 urad, yz: 40 urad, zx: -60 urad, zy: 10 urad}
      k2: {x: 0.5 ppm/(deg/s), y: -0.3 ppm/(deg/s), z: 0.2 ppm/(deg/s)}
      noise: 0.01 deg/sqrt(h)
      g_sensitivity: {x: 0.4 deg/h/g, y: -0.3 deg/h/g, z: 0.5 deg/h/g}
