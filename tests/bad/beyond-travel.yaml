# expect: E401 7:20
tiltlab: 1
procedure: bad
station: stations/limited.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
steps:
  - move middle to 95 deg
