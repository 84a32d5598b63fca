# yaml-language-server: $schema=./tiltlab.schema.json
#
# Noise measured, not assumed: a static hold whose samples the report analyses by the overlapping
# Allan deviation per axis (docs/results.md, "Noise"): ADEV with confidence intervals, and a fit of the
# white-noise density, the bias instability and the random walk (and the quantisation where it shows).
# result.json's `noise.<axis>` carries the fit in the units of the station file's `imu.noise`, so the
# station can carry it (dated) as the model that `tiltlab check` and the reports use for the σ of a
# before/after difference (docs/stations.md, "Noise model").
#
# The hold: the ADEV is computed up to a quarter of it; the shipped resolution procedures use windows
# of up to a few minutes and dead times of seconds, so 4 h covers their τ with many degrees of
# freedom (4 h of station time are about 25 s of wall time on the simulated station). For another
# hold, edit the parameter. The table is at rest throughout: the pose only sets which axis sees gravity.
tiltlab: 1
procedure: noise-allan
title: Static hold for the Allan deviation of every axis
station: stations/paper.yaml
params: {hold: 4 h, settle: 30 s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, middle to 0 deg, inner to 0 deg
  - settle $settle
  - sample $hold as noise
  - stop imu
