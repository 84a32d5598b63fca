# expect: E402 8:28
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 0.02 arcsec}
steps:
  - start imu
  - measure: step inner by $step
    axes: [x]
