# The truth test of an undithered quantised output (tests/reports/test_truth_undeclared.py,
# bench/bench_truth_undeclared.py): steps of 0.5, 0.9, 1.1 and 2 r on x of a 7 ug triad whose output
# has a 5 ug LSB and 1 ug of noise per sample, five first-step repeats each, 60 s dwells, from the
# pose inner = $start (the tests and the bench spread it over one LSB: 1 urad moves x by 1 ug).
tiltlab: 1
procedure: truth-quantised
title: x-axis staircase around 7 ug on an undithered 5 ug LSB (truth test)
station: ../stations/quantised.yaml
params: {unit: 7 urad, start: 0 urad, dwell: 60 s, settle: 2 s, bound: 30 ug}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, middle to 0 deg, inner to $start
  - for: k in [0.5, 0.9, 1.1, 2.0]
    steps:
      - measure: step inner by k * $unit
        axes: [x]
        repeat: 5
        approach: true
        label: staircase
  - home
