# expect: E002 7:2
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
steps:
  - home
 bad: 1
