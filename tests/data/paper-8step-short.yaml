# The paper's 8-step process (procedures/paper-triaxial-8step.yaml) with short dwells, for the
# end-to-end tests of the hardware drivers against the emulators (tests/drivers/test_emulators_e2e.py).
tiltlab: 1
procedure: paper-triaxial-8step-short
title: Tri-axial resolution, 8-step process, short dwells (test variant)
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 0.5 s, settle: 0.3 s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg
  - move inner to 0 deg
  - move middle to 90 deg
  - measure: step inner by $step, middle by $step
    axes: [x, y]
  - move middle to 0 deg
  - measure: step middle by $step
    axes: [z]
  - home
