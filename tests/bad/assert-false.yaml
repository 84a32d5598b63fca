# expect: E407 8:12
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
steps:
  - move middle to 10 deg
  - assert table.middle < 5 deg
