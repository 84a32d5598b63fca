# expect: E117 8:19
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
steps:
  - start imu
  - measure: step inner to 1 deg
    axes: [x]
