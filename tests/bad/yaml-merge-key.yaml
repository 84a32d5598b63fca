# expect: E001 7:5
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
base: &b {a: 1}
steps:
  - <<: *b
