# expect: E002 6:6
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsec
steps:
  - home
