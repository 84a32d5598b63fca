# The truth test of null differences (tests/reports/test_truth_undeclared.py): the staircase of
# truth-staircase.yaml (steps of 0.5, 0.8, 1.25 and 2 r on x), each repeated five times without
# `approach`, in the before-after design (named: a white-only station's default is before-after-back) with 60 s dwells. A repeat's before window follows the
# previous measurement's after window at the same commanded pose with no move between: each such pair is a
# null difference with this dwell (reports/analysis/sigma/repeats.py), 19 of them, in time the procedure
# spends anyway. The repeats are continuations on the dead band, so their own scatter tests nothing.
tiltlab: 1
procedure: truth-null-pairs
title: x-axis staircase around 10 ug, five repeats without approach, before-after, 60 s (truth test)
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
        design: before-after
        label: staircase
  - home
