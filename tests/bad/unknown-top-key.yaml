# expect: E102 5:1
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
setps:
  - home
