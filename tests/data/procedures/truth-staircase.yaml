# The truth test's staircase (tests/test_truth.py, bench/bench_truth.py): steps of 0.5, 0.8, 1.25 and
# 2 times the station's 10 ug resolution on x (at inner = 0 on the paper's chain the x reading is
# sin(inner), so a step of k * 10 urad gives x an increment of k * 10 ug), each repeated twice with
# `approach: true` (every repeat a first step on the dead band) and `design: before-after-back` (a
# linear drift cancels). After a re-centring the output changes by max(0, k r - r/2): ratios 0, 0.375,
# 0.6 and 0.75. The dwell, 20 s, is near the minimum of the estimate's sigma on the drifting stations.
tiltlab: 1
procedure: truth-staircase
title: x-axis staircase around 10 ug with approach and before-after-back (truth test)
station: ../stations/drift-gm.yaml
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
        design: before-after-back
        label: staircase
  - home
