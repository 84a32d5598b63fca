# expect: E109 5:18
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsek}
steps: [home]
