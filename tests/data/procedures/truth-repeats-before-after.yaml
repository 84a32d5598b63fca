# The truth test of a station whose noise model is incomplete (tests/reports/test_truth_undeclared.py,
# bench/bench_truth_undeclared.py): the staircase of truth-staircase.yaml (steps of 0.5, 0.8, 1.25 and 2 r
# on x), each repeated five times with `approach: true` in the before-after design (named: on a white-only
# station the default is before-after-back, docs/dsl.md), 60 s dwells. The
# repeats' scatter measures the σ of a difference at this dwell and dead time, drift included
# (reports/analysis/sigma/repeats.py): 4 steps x 4 = 16 degrees of freedom.
tiltlab: 1
procedure: truth-repeats-before-after
title: x-axis staircase around 10 ug, five first-step repeats, before-after, 60 s (truth test)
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
        design: before-after
        label: staircase
  - home
