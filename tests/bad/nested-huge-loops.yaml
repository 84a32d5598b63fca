# expect: E404 7:5
tiltlab: 1
procedure: bad
station: ../../procedures/stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
steps:
  - repeat: 1000
    steps:
      - repeat: 1000
        steps:
          - wait 1 s
