# yaml-language-server: $schema=./tiltlab.schema.json
#
# Rate mode between two 8 ug resolution measurements on y (docs/dsl.md, "Rate mode"): one turn of the outer frame
# at a constant rate, timed; then the inner frame turning while the IMU is sampled, until its stop.
# A rate segment leaves its frame where it came to rest, which only the run knows, so each frame is
# placed again by an absolute move before the next measure. The open segment and its stop are one
# step (a `repeat: 1` block), so that a step test (tiltlab.testing) can run each step on its own. The rate is a parameter
# (`--param rate=5 deg/s`): `tiltlab check` holds it to the frames' max_rate and the segments' ends
# to their travel, and counts each segment's ramps and braking in the duration.
tiltlab: 1
procedure: rate-segments
title: A timed and an open rate segment between x/y resolution measurements
station: stations/paper.yaml
params: {step: 10 arcsec, bound: 24 ug, dwell: 120 s, settle: 5 s, rate: 10 deg/s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, inner to 0 deg
  - move middle to 1.736542107055 rad     # 99.496534 deg: 8 ug on y (procedures/resolution-staircase.yaml)
  - measure: step middle by $step
    axes: [y]
    approach: true
    design: before-after-back
    label: before the rate segments
  - rotate outer at $rate for 36 s        # 360 deg at 10 deg/s, plus the ramps at max_accel
  - move outer to 0 deg                   # placed again (it went a turn and 5 deg further)
  - repeat: 1                              # one step: the segment, what runs during it, its stop
    steps:
      - rotate inner at -$rate
      - sample 30 s as turning            # the IMU while the inner frame turns
      - stop inner
  - move inner to 0 deg
  - move middle to 1.736542107055 rad     # the same pose again
  - measure: step middle by $step
    axes: [y]
    approach: true
    design: before-after-back
    label: after the rate segments
  - home
  - stop imu
