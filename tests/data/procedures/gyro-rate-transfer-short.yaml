# procedures/gyro-rate-transfer.yaml shortened for a real-time run over the emulators
# (tests/drivers/test_gyro_rate_modbus.py): two rates of each sign per axis, each 2.1 s, one whole
# turn at 180 and at 270 deg/s in the window.
tiltlab: 1
procedure: gyro-rate-transfer-short
title: Gyro rate transfer, two rates of each sign per axis
station: ../stations/rate-table-modbus.yaml
params: {time: 2.1 s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - home
  - for: r in [180 deg/s, -180 deg/s, 270 deg/s, -270 deg/s]
    steps:
      - rotate outer at r for $time as rate    # gyro z
  - move outer to 0 deg
  - for: r in [180 deg/s, -180 deg/s, 270 deg/s, -270 deg/s]
    steps:
      - rotate middle at r for $time as rate   # gyro x
  - move middle to 0 deg
  - for: r in [180 deg/s, -180 deg/s, 270 deg/s, -270 deg/s]
    steps:
      - rotate inner at r for $time as rate    # gyro y
  - home
  - stop imu
