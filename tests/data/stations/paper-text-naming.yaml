# The paper's station with the frames named as the paper's *text* names them (section II-B: "rotate
# the outer frame, inner frame, and middle frame ... by gamma, alpha and beta"): outer about z (gamma),
# middle about y (beta), inner about x (alpha). Everything else as procedures/stations/paper.yaml.
# Under this chain Tables 1 and 2 do not reproduce and the 8-step process's step-4 pose,
# (alpha, beta) = (inner, middle) = (0, 90 deg), lies outside eq. (17); see docs/paper-notes.md.
tiltlab: 1
station: paper-text-naming
title: The paper's station, frames named as the paper's text (inner = alpha about x, middle = beta about y)
scan_period: 10 ms
safe_state: [stop, hold]
table:
  driver: sim
  settle: 2 s
  frames:
    outer:  {axis: z, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    middle: {axis: y, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    inner:  {axis: x, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
imu:
  driver: sim
  mounting: {x: +x, y: +y, z: +z}
  output: gravity-vector
  local_g: 9.80665 m/s^2
  rate: 200 Hz
  resolution: 10 ug
  noise:
    density: 2 ug/sqrt(Hz)
