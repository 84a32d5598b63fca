# yaml-language-server: $schema=./tiltlab.schema.json
#
# A 24-position tumble calibration of the triad on the paper's station: bias K0, scale-factor error s,
# misalignment M and second-order coefficient K2 of each axis, with their sigma (docs/calibration.md).
#
# The 24 positions are three 8-point circles, 45 deg apart, about the body x, y and z axes: every axis
# points up and down twice and the twelve cube edges are visited once, so each axis sees the inputs
# -1, -0.707, 0, +0.707 and +1 g; its square, 0, 0.5 and 1 g^2, separates K2 from K0. `tiltlab check`
# solves each direction for the table's frames on the station's chain, shows the design's rank and
# condition and predicts every parameter's sigma from the noise model (2 ug/sqrt(Hz)) and the dwell:
# about 0.05 ug for a bias, 0.06 ppm for a scale factor, 0.013 arcsec for a misalignment, 0.1 ug/g^2
# for K2. The station's slow bias drift (0.5 ug over 30 min) is not in the model: the run's chi^2 shows
# it, and the report then widens the sigma by sqrt(chi^2/dof).
tiltlab: 1
procedure: calibration-tumble
title: 24-position tumble calibration (bias, scale factor, misalignment, K2)
station: stations/paper.yaml
params: {dwell: 60 s, settle: 5 s}
interlocks: ["not table.fault", "imu.alive"]
steps:
  - start imu
  - home
  - calibrate: tumble 24
    fit: [bias, scale_factor, misalignment, k2]
    label: 24-position tumble
  - home
