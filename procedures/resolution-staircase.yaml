# yaml-language-server: $schema=./tiltlab.schema.json
#
# A staircase of known input increments on the y axis: 0.25, 0.5, 1, 2, 5, 10 and 20 ug, to bracket the
# resolution of the triad by the IEEE 1293 definition (the smallest input increment whose output change
# is at least 50 % of the expected one).
#
# Why 20 ug: the paper's triad is of the 10 ug class (Zhang et al., IEEE Access 8 (2020),
# DOI 10.1109/ACCESS.2020.2979757, IV). A 10 ug rung sits right at the 50 % criterion of such a triad
# (a dead band of 10 ug passes 10 - 10/2 = 5 ug of it), so a bracket needs a rung above it that is
# clearly resolved: 20 ug. The rungs below 10 ug bracket finer triads (the 1 ug test station).
#
# Why a 10 arcsec step: a step of dtheta changes any axis by at most g * dtheta; 2 arcsec gives at most
# 9.70 ug, too little for the 10 and 20 ug rungs. One step size for every rung keeps the rungs
# comparable: only the pose changes.
#
# The dwells: a rung e can only be judged by the 50 % criterion when 3 sigma of the before/after
# difference is below e/2 (engine/criteria.py: the rule of tiltlab check's W452 and of the report's
# below-noise verdict), sigma = N/sqrt(T) with the station's N = 2 ug/sqrt(Hz): T > (6 N / e)^2, i.e.
# more than 2304 s for 0.25 ug, 576 s for 0.5 ug, 144 s for 1 ug, 36 s for 2 ug. Each dwell below is
# about 1.6 times that (3 sigma at 80 % of e/2), so that the sigma the report estimates from the
# samples, which scatters and also sees the slow drift, still leaves the rung decidable. The 0.25 and
# 0.5 ug rungs are measured once: their 2 x 3700 s and 2 x 960 s windows are most of the run's 3.4 h of
# station time (seconds of wall time in simulation), and only a first repeat follows a slew (later
# repeats see the dead band's hysteresis, docs/stations.md).
#
# How the poses were obtained: from the model's inverse on procedures/stations/paper.yaml (eq. (1)
# chain, gravity-vector output), with outer = inner = 0 and the move "middle by 10 arcsec", the middle
# angle at which the exact y increment equals the rung, taking the root just above 90 deg:
#     tiltlab region --station procedures/stations/paper.yaml --move middle=10arcsec --axis y \
#         --over middle --target 0.25ug          (and 0.5ug, 1ug, 2ug, 5ug, 10ug, 20ug)
# i.e. tiltlab.engine.model.angle_for_increment(geom, (0, 0, 0), (0, 10", 0), "y", rung, "middle").
# tests/test_procedures.py re-derives every pose and compares it with this file.
#
# bound: 24 ug, 20 % above the top rung: the check still catches a pose that is off (an increment
# beyond the staircase), and its 1 % floor (0.24 ug) stays below the smallest rung.
tiltlab: 1
procedure: resolution-staircase
title: Resolution staircase on y, 0.25 to 20 ug (poses from the model's inverse)
station: stations/paper.yaml
params: {step: 10 arcsec, bound: 24 ug, dwell: 60 s, settle: 5 s}   # 60 s: decidable from 36 s on at 2 ug
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, inner to 0 deg
  - move middle to 1.575928729121 rad    # 90.294065 deg
  - measure: step middle by $step
    axes: [y]
    return: true
    dwell: 3700 s       # decidable from 2304 s on (3 sigma < 0.125 ug)
    label: 0.25 ug
  - move middle to 1.581085509257 rad    # 90.589527 deg
  - measure: step middle by $step
    axes: [y]
    return: true
    dwell: 960 s        # decidable from 576 s on (3 sigma < 0.25 ug)
    label: 0.5 ug
  - move middle to 1.591400029613 rad    # 91.180505 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 3
    return: true
    dwell: 240 s        # decidable from 144 s on (3 sigma < 0.5 ug)
    label: 1 ug
  - move middle to 1.612036757095 rad    # 92.362903 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 3
    return: true
    label: 2 ug
  - move middle to 1.674088194285 rad    # 95.918188 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 3
    return: true
    label: 5 ug
  - move middle to 1.778528219791 rad    # 101.902161 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 3
    return: true
    label: 10 ug
  - move middle to 1.996001320741 rad    # 114.362452 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 3
    return: true
    label: 20 ug
  - home
  - stop imu
