# A run that stops itself after its first measurement (an assert that cannot hold), so that the reports
# of an aborted run can be tested on the real runtime (tests/test_cmd_report.py).
tiltlab: 1
procedure: abort-after-one
title: One measurement, then a failing assert
station: ../stations/paper-res10ug.yaml
params: {dwell: 5 s, settle: 2 s, bound: 30 ug}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, middle to 0 deg, inner to 0 deg
  - measure: step inner by 15 urad
    axes: [x]
  - assert imu.x > 1 g, "forced stop for the report test"
  - measure: step inner by 15 urad
    axes: [x]
  - home
