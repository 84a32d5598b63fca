# yaml-language-server: $schema=./tiltlab.schema.json
#
# x- and y-axis resolution at three poses inside eq. (17), as in the experiment of section IV of
# Zhang et al., IEEE Access 8 (2020), DOI 10.1109/ACCESS.2020.2979757 (its Table 3): "Three points are
# randomly selected within the range of formula (17), and each point is repeated 3 times. First turn
# the turntable to the specified position. After the turntable is stable, rotate the frame corresponding
# to the axis to be measured for 2 arc seconds". The paper's alpha and beta are the middle and inner
# frames of eq. (1) (procedures/stations/paper.yaml); both are stepped, as in eq. (13) (d alpha = d beta).
#
# The three poses lie within 0.0012 rad of the centre of (17), so `tiltlab check` reports increments of
# a few 1e-9 g: inside the bound, and small against the IMU noise (see docs/checking.md, W451/W452).
tiltlab: 1
procedure: paper-xy-resolution
title: x/y resolution at three poses of eq. (17), 3 repeats each (Zhang et al. 2020, IV, Table 3)
station: stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, middle to 1.5698 rad, inner to 0.0002 rad     # Table 3, first pose
  - measure: step inner by $step, middle by $step
    axes: [x, y]
    repeat: 3
    label: alpha=1.5698 beta=0.0002
  - move middle to 1.5708 rad, inner to -0.0002 rad                     # Table 3, second pose
  - measure: step inner by $step, middle by $step
    axes: [x, y]
    repeat: 3
    label: alpha=1.5708 beta=-0.0002
  # The third pose is only 0.044 deg (middle) and 0.048 deg (inner) from where the second pose's three
  # steps left the table. A move re-centres the simulated triad's resolution dead band only when its
  # peak rate exceeds the IMU's breakaway_rate, i.e. when it is longer than breakaway_rate^2/max_accel
  # = 0.05 deg on this station (docs/stations.md). So repeat 1 of this pose, unlike repeat 1 of the
  # first two, does not follow a slew: it steps on from wherever the band was left, and its unmeasured
  # z (exact increment 9.70 ug) can change by up to the full 9.70 ug rather than 9.70 - 10/2 = 4.70 ug.
  # Read it like repeats 2 and 3 (the paper's Table 3 does not say what its table did between poses).
  - move middle to 1.5716 rad, inner to -0.001 rad                      # Table 3, third pose
  - measure: step inner by $step, middle by $step
    axes: [x, y]
    repeat: 3
    label: alpha=1.5716 beta=-0.001
  - home
  - stop imu
