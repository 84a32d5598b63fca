# expect: E111 5:17
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {bound: 1 deg}
steps: [home]
