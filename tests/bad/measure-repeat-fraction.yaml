# expect: E114 10:13
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
steps:
  - start imu
  - measure: step inner by $step
    axes: [x]
    repeat: 2.5
