# The design that works on an undithered quantised output (tests/reports/test_truth_undeclared.py,
# bench/bench_truth_undeclared.py): truth-quantised.yaml's staircase with its five first-step repeats'
# starting points spread over one LSB (`spread: 5 urad`: 1 urad of inner moves x by 1 ug, the LSB is
# 5 ug), so the mean of the five differences is the true output change and the report judges that
# mean with the σ of its scatter (docs/results.md, "A quantised output").
tiltlab: 1
procedure: truth-quantised-spread
title: x-axis staircase around 7 ug on an undithered 5 ug LSB, starts spread over one LSB (truth test)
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
        spread: 5 urad
        label: staircase
  - home
