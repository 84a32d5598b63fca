# expect: E108 5:8
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
steps: []
