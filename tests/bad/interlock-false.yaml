# expect: E409 6:15
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
interlocks: ["table.middle < 45 deg"]
steps:
  - move middle to 90 deg
  - home
