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
  - move middle to 1.5716 rad, inner to -0.001 rad                      # Table 3, third pose
  - measure: step inner by $step, middle by $step
    axes: [x, y]
    repeat: 3
    label: alpha=1.5716 beta=-0.001
  - home
  - stop imu
