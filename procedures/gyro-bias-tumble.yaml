# yaml-language-server: $schema=./tiltlab.schema.json
#
# The gyros' bias from static positions (docs/gyro.md): eight poses at rest, each axis up and down
# once and horizontal in the others, each sampled as `bias`. At rest a gyro reads the earth's rate
# along its axis, Ω·(cos φ, 0, sin φ) in the navigation frame at the station's latitude φ (15.041
# deg/h at most): the report subtracts it, pose by pose, and gives result.json's `gyro.<axis>.bias_dph`
# as the weighted mean of what is left (its scale factor, nonlinearity and asymmetry are null: the
# rate transfer measures those). Up and down once each, a g-sensitivity adds as much as it takes away.
tiltlab: 1
procedure: gyro-bias-tumble
title: Gyro bias from eight static positions, the earth's rate subtracted
station: stations/rate-table.yaml
params: {dwell: 120 s, settle: 5 s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - repeat: 1                     # one step per pose: placed, settled, sampled
    steps:
      - move outer to 0 deg, middle to 0 deg, inner to 0 deg   # x north, y west, z up
      - settle $settle
      - sample $dwell as bias
  - repeat: 1                     # one step per pose: placed, settled, sampled
    steps:
      - move outer to 180 deg, middle to 0 deg, inner to 0 deg   # x south, z up
      - settle $settle
      - sample $dwell as bias
  - repeat: 1                     # one step per pose: placed, settled, sampled
    steps:
      - move outer to 0 deg, middle to 180 deg, inner to 0 deg   # x north, z down
      - settle $settle
      - sample $dwell as bias
  - repeat: 1                     # one step per pose: placed, settled, sampled
    steps:
      - move outer to 180 deg, middle to 180 deg, inner to 0 deg   # x south, z down
      - settle $settle
      - sample $dwell as bias
  - repeat: 1                     # one step per pose: placed, settled, sampled
    steps:
      - move outer to 0 deg, middle to 0 deg, inner to 90 deg   # x down (inner +90)
      - settle $settle
      - sample $dwell as bias
  - repeat: 1                     # one step per pose: placed, settled, sampled
    steps:
      - move outer to 0 deg, middle to 0 deg, inner to -90 deg   # x up
      - settle $settle
      - sample $dwell as bias
  - repeat: 1                     # one step per pose: placed, settled, sampled
    steps:
      - move outer to 0 deg, middle to 90 deg, inner to 0 deg   # y up (middle +90)
      - settle $settle
      - sample $dwell as bias
  - repeat: 1                     # one step per pose: placed, settled, sampled
    steps:
      - move outer to 0 deg, middle to -90 deg, inner to 0 deg   # y down
      - settle $settle
      - sample $dwell as bias
  - home
  - stop imu
