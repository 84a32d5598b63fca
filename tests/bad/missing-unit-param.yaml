# expect: E110 5:33
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsec, dwell: 60}
steps: [home]
