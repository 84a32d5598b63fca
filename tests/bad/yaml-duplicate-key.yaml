# expect: E003 6:1
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
steps: [home]
steps: [home]
