# expect: E105 7:5
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
steps:
  - spin inner to 5 deg
