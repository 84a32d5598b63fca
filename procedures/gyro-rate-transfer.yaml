# yaml-language-server: $schema=./tiltlab.schema.json
#
# The gyros' rate transfer (IEEE 952's scale-factor test, docs/gyro.md): each gyro axis in turn along
# a turning frame, at ± rates over the table's range; each rate a measured segment (`… as rate`) whose
# whole revolutions the report averages, so that the earth's rate across the axis and the
# g-sensitivity to the turning gravity average out. result.json's `gyro.<axis>` has the bias, the
# scale factor, the nonlinearity and the asymmetry with their σ, and every point (docs/results.md).
#
# At zero on every frame the chain of stations/rate-table.yaml puts the IMU's z axis on the outer
# frame's, x on the middle's and y on the inner's. 24.1 s at each rate: 2 whole turns at 30 deg/s,
# 18 at 270 deg/s (a two-scan guard after the ramp is left out of the window).
tiltlab: 1
procedure: gyro-rate-transfer
title: Gyro scale factor, nonlinearity and asymmetry from ± rates on each axis
station: stations/rate-table.yaml
params: {time: 24.1 s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - home
  - for: r in [30 deg/s, -30 deg/s, 90 deg/s, -90 deg/s, 180 deg/s, -180 deg/s, 270 deg/s, -270 deg/s]
    steps:
      - rotate outer at r for $time as rate    # gyro z
  - move outer to 0 deg
  - for: r in [30 deg/s, -30 deg/s, 90 deg/s, -90 deg/s, 180 deg/s, -180 deg/s, 270 deg/s, -270 deg/s]
    steps:
      - rotate middle at r for $time as rate   # gyro x
  - move middle to 0 deg
  - for: r in [30 deg/s, -30 deg/s, 90 deg/s, -90 deg/s, 180 deg/s, -180 deg/s, 270 deg/s, -270 deg/s]
    steps:
      - rotate inner at r for $time as rate    # gyro y
  - home
  - stop imu
