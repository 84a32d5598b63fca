# yaml-language-server: $schema=./tiltlab.schema.json
#
# z-axis resolution at three poses inside eq. (18), as in the experiment of section IV of Zhang et al.,
# IEEE Access 8 (2020), DOI 10.1109/ACCESS.2020.2979757 (its Table 4): three points within (18), each
# repeated 3 times, stepping the frames by 2 arcsec after the table is stable. The paper's alpha and beta
# are the middle and inner frames of eq. (1) (procedures/stations/paper.yaml); both are stepped, as in
# eq. (13) (d alpha = d beta).
#
# |alpha + beta| <= 0.0008 rad at all three poses, next to the centre of (18): the z increment of the
# step, about g * sin(alpha + beta) * 2 * 2 arcsec, is 1e-9 to 1e-8 g there, below 1 % of the bound;
# `tiltlab check` prints every one and says so (docs/checking.md, W451).
tiltlab: 1
procedure: paper-z-resolution
title: z resolution at three poses of eq. (18), 3 repeats each (Zhang et al. 2020, IV, Table 4)
station: stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, middle to 0.0005 rad, inner to 0.0002 rad      # Table 4, first pose
  - measure: step inner by $step, middle by $step
    axes: [z]
    repeat: 3
    label: alpha=0.0005 beta=0.0002
  - move middle to 0.0003 rad, inner to 0.0003 rad                      # Table 4, second pose
  - measure: step inner by $step, middle by $step
    axes: [z]
    repeat: 3
    label: alpha=0.0003 beta=0.0003
  - move middle to 0.0003 rad, inner to -0.0004 rad                     # Table 4, third pose
  - measure: step inner by $step, middle by $step
    axes: [z]
    repeat: 3
    label: alpha=0.0003 beta=-0.0004
  - home
  - stop imu
