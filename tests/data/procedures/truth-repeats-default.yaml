# The truth test of the default design (tests/reports/test_truth_undeclared.py,
# bench/bench_truth_undeclared.py): truth-repeats-before-after.yaml's staircase with no `design:`, so each
# measure takes the station's default (docs/dsl.md): before-after-back where the noise model is white only,
# before-after where it declares a drift.
tiltlab: 1
procedure: truth-repeats-default
title: x-axis staircase around 10 ug, five first-step repeats, the station's default design, 60 s (truth test)
station: ../stations/drift-gm.yaml
params: {unit: 10 urad, dwell: 60 s, settle: 2 s, bound: 30 ug}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, middle to 0 deg, inner to 0 deg
  - for: k in [0.5, 0.8, 1.25, 2.0]
    steps:
      - measure: step inner by k * $unit
        axes: [x]
        repeat: 5
        approach: true
        label: staircase
  - home
