# No measure step, two named sample windows: the reports of a run without measurements
# (tests/test_cmd_report.py).
tiltlab: 1
procedure: sample-windows
title: Two named sample windows, level and tilted by 90 deg
station: ../stations/paper-res10ug.yaml
steps:
  - start imu
  - move outer to 0 deg, middle to 0 deg, inner to 0 deg
  - sample 3 s as level
  - move inner to 90 deg
  - sample 3 s as tilted
  - home
