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
# of up to a few minutes and dead times of seconds. 8 h covers their τ with enough degrees of freedom
# that the fit's σ of a 20 s or 60 s difference is within 10 % of the truth on a drifting sensor (a 4 h
# hold scatters about 4.5 % at one standard deviation on a random walk, and misses 10 % about once in 40
# holds; docs/results.md, "Noise"). For another hold, edit the parameter or pass --param "hold=...". The table is at rest throughout: the pose only sets which axis sees gravity.
tiltlab: 1
procedure: noise-allan
title: Static hold for the Allan deviation of every axis
station: stations/paper.yaml
params: {hold: 8 h, settle: 30 s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, middle to 0 deg, inner to 0 deg
  - settle $settle
  - sample $hold as noise
  - stop imu
