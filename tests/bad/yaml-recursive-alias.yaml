# expect: E001 5:18
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
steps: &s [home, *s]
