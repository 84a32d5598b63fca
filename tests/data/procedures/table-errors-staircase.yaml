# The staircase of the table-errors truth test (tests/reports/test_table_error_truth.py,
# bench/bench_table_errors.py): steps of 0.5, 0.8, 1.25 and 2 times the station's 10 ug resolution on x
# (at inner = 0 on the paper's chain a step of k * 10 urad gives x an increment of about k * 10 ug), each
# repeated twice with `approach: true` (every repeat a first step on the dead band) on a table whose
# step repeatability is declared (tests/data/stations/table-errors.yaml).
tiltlab: 1
procedure: table-errors-staircase
title: x-axis staircase around 10 ug on a table with declared errors (truth test)
station: ../stations/table-errors.yaml
params: {unit: 10 urad, dwell: 20 s, settle: 2 s, bound: 30 ug}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, middle to 0 deg, inner to 0 deg
  - for: k in [0.5, 0.8, 1.25, 2.0]
    steps:
      - measure: step inner by k * $unit
        axes: [x]
        repeat: 2
        approach: true
        label: staircase
  - home
